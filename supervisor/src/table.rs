//! Text tables for the terminal: every column as wide as its widest cell, two spaces between
//! columns, so a large value never runs into its neighbour (fixed widths printed
//! `432013.31330642.9` for an ITAE beside an effort). Widths count characters, not bytes
//! (`ψ`, `τ`, `µ`).

/// How a column's cells line up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// Text: flush left.
    Left,
    /// Numbers: flush right.
    Right,
}

/// A table built row by row and rendered once every width is known.
#[derive(Debug, Clone)]
pub struct Table {
    align: Vec<Align>,
    rows: Vec<Vec<String>>,
}

/// Space between two columns.
const GAP: usize = 2;

impl Table {
    /// A table whose columns line up as `align` says; `header` is its first row.
    pub fn new(align: &[Align], header: &[&str]) -> Self {
        let mut t = Self {
            align: align.to_vec(),
            rows: Vec::new(),
        };
        t.row(header.iter().map(|h| h.to_string()).collect());
        t
    }

    /// Appends a row; missing trailing cells are empty, extra ones are dropped.
    pub fn row(&mut self, mut cells: Vec<String>) {
        cells.resize(self.align.len(), String::new());
        self.rows.push(cells);
    }

    /// The rows, each ending in a newline and without trailing spaces.
    pub fn render(&self) -> String {
        let width = |c: usize| {
            self.rows
                .iter()
                .map(|r| r[c].chars().count())
                .max()
                .unwrap_or(0)
        };
        let widths: Vec<usize> = (0..self.align.len()).map(width).collect();
        let mut out = String::new();
        for r in &self.rows {
            let mut line = String::new();
            for (c, cell) in r.iter().enumerate() {
                if c > 0 {
                    line.push_str(&" ".repeat(GAP));
                }
                let pad = " ".repeat(widths[c] - cell.chars().count());
                match self.align[c] {
                    Align::Left => {
                        line.push_str(cell);
                        line.push_str(&pad);
                    }
                    Align::Right => {
                        line.push_str(&pad);
                        line.push_str(cell);
                    }
                }
            }
            out.push_str(line.trim_end());
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_fit_their_widest_cell_and_never_touch() {
        let mut t = Table::new(
            &[Align::Left, Align::Right, Align::Right],
            &["axis", "ITAE", "τ"],
        );
        t.row(vec![
            "ψ [rad]".into(),
            "432013.31".into(),
            "330642.9".into(),
        ]);
        t.row(vec!["x".into(), "1.5".into(), String::new()]);
        let text = t.render();
        assert_eq!(
            text,
            "axis          ITAE         τ\n\
             ψ [rad]  432013.31  330642.9\n\
             x              1.5\n"
        );
    }
}
