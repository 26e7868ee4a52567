//! Which cells each sparse layer must compute: those near an occupied cell, and the border.

/// A cell farther than any layer looks.
const FAR: u8 = u8::MAX;

#[derive(Debug, Clone)]
pub(super) struct Activity {
    rows: usize,
    columns: usize,
    /// Per cell, the Chebyshev distance to the nearest occupied cell (FAR beyond reach).
    distance: Vec<u8>,
    touched: Vec<u32>,
    border: Vec<u32>,
    /// Per layer k (from 1), the cells it computes this frame, in memory order.
    pub active: Vec<Vec<u32>>,
}

impl Activity {
    /// An activity map for the grid; its buffers come with [`Self::allocate`].
    pub fn new(rows: usize, columns: usize, layers: usize) -> Self {
        Activity {
            rows,
            columns,
            distance: Vec::new(),
            touched: Vec::new(),
            border: Vec::new(),
            active: vec![Vec::new(); layers],
        }
    }

    /// The per-cell distance map (1 B a cell) and the border's cells, in memory order.
    pub fn allocate(&mut self) -> Result<(), std::collections::TryReserveError> {
        let (rows, columns) = (self.rows, self.columns);
        self.distance.try_reserve_exact(rows * columns)?;
        self.distance.resize(rows * columns, FAR);
        let top_and_bottom = (0..columns).chain(if rows > 1 {
            (rows - 1) * columns..rows * columns
        } else {
            0..0
        });
        let sides =
            (1..rows.saturating_sub(1)).flat_map(|y| [y * columns, y * columns + columns - 1]);
        self.border = top_and_bottom.chain(sides).map(|i| i as u32).collect();
        self.border.sort_unstable();
        self.border.dedup();
        Ok(())
    }

    /// Layer k's output differs from its background only within distance k of an
    /// occupied cell (a 3×3 kernel reaches one cell further per layer), and, from the
    /// second layer on, on the border, where the zero padding meets a non-zero
    /// background.
    pub fn compute(&mut self, occupied: &[u32]) {
        let reach = self.active.len() as isize;
        let (rows, columns) = (self.rows as isize, self.columns as isize);
        for &cell in occupied {
            let (y, x) = (
                (cell as usize / self.columns) as isize,
                (cell as usize % self.columns) as isize,
            );
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let (ny, nx) = (y + dy, x + dx);
                    if !(0..rows).contains(&ny) || !(0..columns).contains(&nx) {
                        continue;
                    }
                    let n = (ny * columns + nx) as usize;
                    let d = dy.abs().max(dx.abs()) as u8;
                    if self.distance[n] == FAR {
                        self.touched.push(n as u32);
                    }
                    self.distance[n] = self.distance[n].min(d);
                }
            }
        }
        self.touched.sort_unstable();
        for (k, active) in self.active.iter_mut().enumerate() {
            let layer = k as u8 + 1;
            active.clear();
            active.extend(
                self.touched
                    .iter()
                    .copied()
                    .filter(|&c| self.distance[c as usize] <= layer),
            );
            if layer >= 2 {
                active.extend(
                    self.border
                        .iter()
                        .copied()
                        .filter(|&c| self.distance[c as usize] > layer),
                );
            }
        }
        for &c in &self.touched {
            self.distance[c as usize] = FAR;
        }
        self.touched.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_occupied_cell_activates_its_neighbourhoods_and_the_border() {
        let mut a = Activity::new(10, 12, 2);
        a.allocate().unwrap();
        a.compute(&[5 * 12 + 6]);
        assert_eq!(a.active[0].len(), 9);
        let ring = 2 * 12 + 2 * 8;
        assert_eq!(a.active[1].len(), 25 + ring);
        // A second frame starts from nothing.
        a.compute(&[0]);
        assert_eq!(a.active[0], vec![0, 1, 12, 13]);
    }
}
