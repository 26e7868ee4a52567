//! Errors as the one line the binary prints: the context chain joined, nothing repeated,
//! and any control character from a file's contents escaped.

/// The error and its causes joined by `: `, leaving out a cause whose text the line already
/// holds (some errors print their source in their own message too), control characters
/// escaped: [`pixor_runtime::one_line`] over anyhow's chain of contexts.
pub fn one_line(error: &anyhow::Error) -> String {
    pixor_runtime::one_line(error.as_ref())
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
