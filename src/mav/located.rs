//! Errors in configuration files, located as `file:line:column` (what users fix by hand:
//! scenarios, airframes, simulator and daemon configurations). TOML gives byte spans; this
//! turns them into 1-based lines and columns (in characters).

/// A problem in a file, located.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}:{line}:{col}: {msg}")]
pub struct Located {
    pub file: String,
    pub line: usize,
    pub col: usize,
    pub msg: String,
}

/// Byte offset to 1-based line and column (in characters).
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let before = text.get(..offset.min(text.len())).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

impl Located {
    /// `msg` at byte `offset` of `text`, the contents of `file`.
    pub fn at(text: &str, file: &str, offset: usize, msg: impl Into<String>) -> Located {
        let (line, col) = line_col(text, offset);
        Located {
            file: file.to_string(),
            line,
            col,
            msg: msg.into(),
        }
    }

    /// A TOML syntax or type error, where the parser says it is.
    pub fn toml(text: &str, file: &str, e: &toml::de::Error) -> Located {
        Located::at(
            text,
            file,
            e.span().map_or(0, |s| s.start),
            e.message().trim(),
        )
    }

    /// A file that cannot be read at all (`what` it should have held).
    pub fn unreadable(file: &str, what: &str, e: &std::io::Error) -> Located {
        Located {
            file: file.to_string(),
            line: 1,
            col: 1,
            msg: format!("cannot read the {what}: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_columns_count_characters_from_one() {
        let text = "a = 1\nbé = x\n";
        assert_eq!(line_col(text, 0), (1, 1));
        assert_eq!(line_col(text, 6), (2, 1));
        assert_eq!(line_col(text, text.find('x').unwrap()), (2, 6));
        assert_eq!(line_col(text, 10_000), (3, 1));
    }
}
