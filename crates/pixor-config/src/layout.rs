//! The input channel layout: which BEV channel holds what, by name.

use crate::ConfigError;

/// What happens to points whose height falls outside the ROI's z range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OutOfRange {
    /// Two extra channels flag columns with a point below z min and at or above z max
    /// (the paper's 38-channel input).
    Channels,
    /// Such points are dropped before voxelizing (philip-huang/PIXOR's 36 channels).
    Drop,
}

/// The channel layout: `height_slices` occupancy channels, then the out-of-range
/// channels if any, then the mean reflectance of the column's kept points.
///
/// Names are `occupancy_z00` … `occupancy_zNN`, `below_z_min`, `above_z_max` and
/// `reflectance_mean`; with [`OutOfRange::Drop`] the points outside z are not kept,
/// so the reflectance is the mean over in-range points only.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelLayout {
    /// Occupancy channels, one per height slice; at least 1 in a parsed layout.
    pub height_slices: usize,
    /// Whether points outside the z range get channels or are dropped.
    pub out_of_range: OutOfRange,
}

/// Name of the channel flagging columns with a point below z min.
pub const BELOW_Z_MIN: &str = "below_z_min";
/// Name of the channel flagging columns with a point at or above z max.
pub const ABOVE_Z_MAX: &str = "above_z_max";
/// Name of the mean-reflectance channel, always the last.
pub const REFLECTANCE_MEAN: &str = "reflectance_mean";

fn occupancy_name(k: usize) -> String {
    format!("occupancy_z{k:02}")
}

impl ChannelLayout {
    /// Channels of the input: the slices, 2 out-of-range channels if any, reflectance.
    pub fn channel_count(&self) -> usize {
        self.height_slices
            + match self.out_of_range {
                OutOfRange::Channels => 2,
                OutOfRange::Drop => 0,
            }
            + 1
    }

    /// Index of the below-z-min channel; the above-z-max channel follows it.
    pub fn below_channel(&self) -> Option<usize> {
        (self.out_of_range == OutOfRange::Channels).then_some(self.height_slices)
    }

    /// Index of the mean-reflectance channel, the last one.
    pub fn reflectance_channel(&self) -> usize {
        self.channel_count() - 1
    }

    /// The channel names in order, as
    /// [`DetectorConfig::channels`](crate::DetectorConfig::channels) stores them;
    /// [`ChannelLayout::from_names`] reads them back.
    pub fn names(&self) -> Vec<String> {
        let mut names: Vec<String> = (0..self.height_slices).map(occupancy_name).collect();
        if self.out_of_range == OutOfRange::Channels {
            names.push(BELOW_Z_MIN.into());
            names.push(ABOVE_Z_MAX.into());
        }
        names.push(REFLECTANCE_MEAN.into());
        names
    }

    /// Recognizes a layout from its names; any other list is refused
    /// ([`ConfigError::Invalid`]), naming the first channel that does not fit, and so is
    /// a list without occupancy channels.
    pub fn from_names(names: &[String]) -> Result<Self, ConfigError> {
        let height_slices = names
            .iter()
            .enumerate()
            .take_while(|(k, n)| **n == occupancy_name(*k))
            .count();
        let rest: Vec<&str> = names[height_slices..].iter().map(String::as_str).collect();
        let out_of_range = match rest.as_slice() {
            [BELOW_Z_MIN, ABOVE_Z_MAX, REFLECTANCE_MEAN] => OutOfRange::Channels,
            [REFLECTANCE_MEAN] => OutOfRange::Drop,
            _ => {
                return Err(ConfigError::Invalid(format!(
                    "channels: unsupported layout from channel {height_slices} ({:?}); expected \
                     occupancy_z00.. then [below_z_min, above_z_max,] reflectance_mean",
                    rest.first().copied().unwrap_or("<end>")
                )))
            }
        };
        if height_slices == 0 {
            return Err(ConfigError::Invalid("channels: no occupancy slices".into()));
        }
        Ok(ChannelLayout {
            height_slices,
            out_of_range,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_for_both_layouts() {
        for out_of_range in [OutOfRange::Channels, OutOfRange::Drop] {
            let layout = ChannelLayout {
                height_slices: 35,
                out_of_range,
            };
            let names = layout.names();
            assert_eq!(names.len(), layout.channel_count());
            assert_eq!(ChannelLayout::from_names(&names).unwrap(), layout);
        }
        assert_eq!(
            ChannelLayout {
                height_slices: 35,
                out_of_range: OutOfRange::Channels
            }
            .channel_count(),
            38
        );
        assert_eq!(
            ChannelLayout {
                height_slices: 35,
                out_of_range: OutOfRange::Drop
            }
            .channel_count(),
            36
        );
    }

    #[test]
    fn unknown_layout_is_refused() {
        let mut names = ChannelLayout {
            height_slices: 3,
            out_of_range: OutOfRange::Drop,
        }
        .names();
        names.insert(1, "density".into());
        let err = ChannelLayout::from_names(&names).unwrap_err().to_string();
        assert!(err.contains("density"), "{err}");
    }
}
