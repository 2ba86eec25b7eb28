//! Pre- and postconditions of the working memory: boolean expressions over
//! named facts of the world (`tool(tap)`, `busy`, `waypoint(3.approach).reached`,
//! `tapped(3)`), with `and`, `or`, `not` and parentheses (`not` binds
//! tightest, then `and`, then `or`). `true` and `false` are constants.

use std::collections::BTreeSet;

/// A parsed condition.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Expr {
    /// Always true.
    True,
    /// A fact; true when the world holds it.
    Fact(String),
    /// Negation.
    Not(Box<Expr>),
    /// Conjunction.
    And(Box<Expr>, Box<Expr>),
    /// Disjunction.
    Or(Box<Expr>, Box<Expr>),
}

impl Expr {
    /// Parse `text`; the error says where and what.
    pub fn parse(text: &str) -> Result<Expr, String> {
        let tokens = tokenize(text)?;
        let mut p = Parser { t: &tokens, i: 0 };
        if tokens.is_empty() {
            return Ok(Expr::True);
        }
        let e = p.or()?;
        match p.t.get(p.i) {
            None => Ok(e),
            Some(tok) => Err(format!("unexpected `{tok}` in `{text}`")),
        }
    }

    /// The value over the facts that hold.
    pub fn eval(&self, facts: &BTreeSet<String>) -> bool {
        match self {
            Expr::True => true,
            Expr::Fact(f) => f == "true" || (f != "false" && facts.contains(f)),
            Expr::Not(e) => !e.eval(facts),
            Expr::And(a, b) => a.eval(facts) && b.eval(facts),
            Expr::Or(a, b) => a.eval(facts) || b.eval(facts),
        }
    }

    /// Every fact it mentions.
    pub fn facts(&self, out: &mut Vec<String>) {
        match self {
            Expr::True => {}
            Expr::Fact(f) => out.push(f.clone()),
            Expr::Not(e) => e.facts(out),
            Expr::And(a, b) | Expr::Or(a, b) => {
                a.facts(out);
                b.facts(out);
            }
        }
    }
}

fn tokenize(text: &str) -> Result<Vec<String>, String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut depth = 0i32; // parentheses inside a fact name: `tool(tap)`
    for ch in text.chars() {
        match ch {
            '(' if cur.is_empty() => out.push("(".into()),
            '(' => {
                depth += 1;
                cur.push(ch);
            }
            ')' if depth > 0 => {
                depth -= 1;
                cur.push(ch);
            }
            ')' => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
                out.push(")".into());
            }
            c if c.is_whitespace() && depth == 0 => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
            c if c.is_alphanumeric() || "_.-".contains(c) => cur.push(c),
            c => return Err(format!("unexpected character `{c}` in `{text}`")),
        }
    }
    if depth != 0 {
        return Err(format!("unbalanced parentheses in `{text}`"));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    Ok(out)
}

struct Parser<'a> {
    t: &'a [String],
    i: usize,
}

impl Parser<'_> {
    fn peek(&self) -> Option<&str> {
        self.t.get(self.i).map(String::as_str)
    }
    fn or(&mut self) -> Result<Expr, String> {
        let mut e = self.and()?;
        while self.peek() == Some("or") {
            self.i += 1;
            e = Expr::Or(Box::new(e), Box::new(self.and()?));
        }
        Ok(e)
    }
    fn and(&mut self) -> Result<Expr, String> {
        let mut e = self.not()?;
        while self.peek() == Some("and") {
            self.i += 1;
            e = Expr::And(Box::new(e), Box::new(self.not()?));
        }
        Ok(e)
    }
    fn not(&mut self) -> Result<Expr, String> {
        if self.peek() == Some("not") {
            self.i += 1;
            return Ok(Expr::Not(Box::new(self.not()?)));
        }
        self.atom()
    }
    fn atom(&mut self) -> Result<Expr, String> {
        match self.peek() {
            Some("(") => {
                self.i += 1;
                let e = self.or()?;
                if self.peek() != Some(")") {
                    return Err("missing `)`".into());
                }
                self.i += 1;
                Ok(e)
            }
            Some(w @ ("and" | "or" | ")")) => Err(format!("`{w}` where a fact was expected")),
            Some(f) => {
                let f = f.to_string();
                self.i += 1;
                Ok(Expr::Fact(f))
            }
            None => Err("the condition ends where a fact was expected".into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn facts(f: &[&str]) -> BTreeSet<String> {
        f.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn parses_and_evaluates_the_papers_conditions() {
        let e = Expr::parse("tool(tap) and not busy").unwrap();
        assert!(e.eval(&facts(&["tool(tap)"])));
        assert!(!e.eval(&facts(&["tool(tap)", "busy"])));
        assert!(!e.eval(&facts(&[])));
        let e = Expr::parse("tool(tap) and waypoint(3.approach).reached").unwrap();
        assert!(e.eval(&facts(&["tool(tap)", "waypoint(3.approach).reached"])));
        let e = Expr::parse("not (a or b) and c").unwrap();
        assert!(e.eval(&facts(&["c"])) && !e.eval(&facts(&["a", "c"])));
        assert_eq!(Expr::parse("").unwrap(), Expr::True);
        assert!(Expr::parse("a and").is_err());
        assert!(Expr::parse("a b").is_err());
        assert!(Expr::parse("tool(tap").is_err());
        assert!(Expr::parse("a & b").is_err());
    }
}
