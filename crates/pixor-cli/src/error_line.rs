//! Errors as the one line the binary prints: the context chain joined, nothing repeated,
//! and any control character from a file's contents escaped.

/// The error and its causes joined by `: `, leaving out a cause whose text the line already
/// holds (some errors print their source in their own message too). Strings quoted from a
/// file (a tensor name, a TOML value, an ONNX node name) may hold newlines: they are written
/// as `\n`, so a message is always one line.
pub fn one_line(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if !line.contains(&text) {
            if !line.is_empty() {
                line.push_str(": ");
            }
            line.push_str(&text);
        }
    }
    escape_controls(&line)
}

fn escape_controls(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_debug().to_string()
            } else {
                c.to_string()
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn causes_join_once_and_newlines_are_escaped() {
        let inner = anyhow::anyhow!("unknown variant `c\nter`, expected `center`");
        let err = Err::<(), _>(inner)
            .context("profile.toml: invalid profile")
            .unwrap_err();
        assert_eq!(
            one_line(&err),
            "profile.toml: invalid profile: unknown variant `c\\nter`, expected `center`"
        );
        let repeated = Err::<(), _>(anyhow::anyhow!("disk full"))
            .context("out.json: disk full")
            .unwrap_err();
        assert_eq!(one_line(&repeated), "out.json: disk full");
        let tab = anyhow::anyhow!("a\tb\u{1b}c");
        assert_eq!(one_line(&tab), "a\\tb\\u{1b}c");
    }
}
