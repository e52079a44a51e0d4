//! The calibration data file: `{"mode": ..., "samples": [{"base_T_flange": 4x4,
//! "cam_T_target": 4x4}, ...]}` with row-major matrices in metres.
//!
//! Parsing walks the JSON by hand so that every problem is reported at once with its path
//! (`samples[3].cam_T_target[1][2]`). `NaN` and `Infinity`, which some JSON writers emit
//! although JSON has no such tokens, are read so they can be reported as non-finite values
//! with their path instead of as a bare syntax error.

use super::{CalibrationError, Mode, Sample};
use crate::spatial::{pose_from_rows, pose_to_rows};
use serde_json::{json, Map, Value};

/// One problem in an input file, with the path of the offending value.
#[derive(Debug, Clone, PartialEq)]
pub struct InputProblem {
    pub path: String,
    pub message: String,
}

impl std::fmt::Display for InputProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// `None` when the file does not say; the caller must then supply the mode.
    pub mode: Option<Mode>,
    pub samples: Vec<Sample>,
}

impl Dataset {
    /// The file format, with matrices as row-major nested lists.
    pub fn to_json(&self) -> Value {
        let samples: Vec<Value> = self
            .samples
            .iter()
            .map(|s| {
                json!({"base_T_flange": pose_to_rows(&s.base_T_flange),
                       "cam_T_target": pose_to_rows(&s.cam_T_target)})
            })
            .collect();
        let mut obj = Map::new();
        if let Some(mode) = self.mode {
            obj.insert("mode".into(), json!(mode.name()));
        }
        obj.insert("samples".into(), Value::Array(samples));
        Value::Object(obj)
    }
}

use crate::json_text::{mark_non_finite_tokens, NON_FINITE_MARK};

fn describe(v: &Value) -> String {
    match v {
        Value::String(s) if s.starts_with(NON_FINITE_MARK) => {
            format!("{} is not a finite number", &s[NON_FINITE_MARK.len()..])
        }
        Value::Null => "null is not a number".into(),
        Value::Bool(b) => format!("{b} is not a number"),
        Value::String(s) => format!("string \"{s}\" is not a number"),
        Value::Array(_) => "an array is not a number".into(),
        Value::Object(_) => "an object is not a number".into(),
        Value::Number(n) => format!("{n} is not a finite number"),
    }
}

fn read_matrix(v: &Value, path: &str, problems: &mut Vec<InputProblem>) -> Option<[[f64; 4]; 4]> {
    let problem = |problems: &mut Vec<InputProblem>, path: String, message: String| {
        problems.push(InputProblem { path, message })
    };
    let Some(rows) = v.as_array() else {
        problem(
            problems,
            path.into(),
            "expected a 4x4 matrix (array of 4 rows)".into(),
        );
        return None;
    };
    if rows.len() != 4 {
        problem(
            problems,
            path.into(),
            format!("expected 4 rows, got {}", rows.len()),
        );
        return None;
    }
    let mut m = [[0.0; 4]; 4];
    let mut ok = true;
    for (r, row) in rows.iter().enumerate() {
        let Some(cols) = row.as_array() else {
            problem(
                problems,
                format!("{path}[{r}]"),
                "expected a row of 4 numbers".into(),
            );
            ok = false;
            continue;
        };
        if cols.len() != 4 {
            problem(
                problems,
                format!("{path}[{r}]"),
                format!("expected 4 numbers, got {}", cols.len()),
            );
            ok = false;
            continue;
        }
        for (c, x) in cols.iter().enumerate() {
            match x.as_f64().filter(|x| x.is_finite()) {
                Some(x) => m[r][c] = x,
                None => {
                    problem(problems, format!("{path}[{r}][{c}]"), describe(x));
                    ok = false;
                }
            }
        }
    }
    if !ok {
        return None;
    }
    Some(m)
}

/// Parses and validates a data file; every problem is reported at once.
pub fn parse_dataset(text: &str) -> Result<Dataset, CalibrationError> {
    let fail = |path: &str, message: String| {
        CalibrationError::Input(vec![InputProblem {
            path: path.into(),
            message,
        }])
    };
    let value: Value = serde_json::from_str(&mark_non_finite_tokens(text).0)
        .map_err(|e| fail("(file)", format!("not valid JSON: {e}")))?;
    let Some(obj) = value.as_object() else {
        return Err(fail(
            "(file)",
            "expected a JSON object with \"mode\" and \"samples\"".into(),
        ));
    };
    let mut problems = Vec::new();
    for key in obj.keys() {
        if key != "mode" && key != "samples" {
            problems.push(InputProblem {
                path: key.clone(),
                message: "unknown field (expected mode, samples)".into(),
            });
        }
    }
    let mode = match obj.get("mode") {
        None => None,
        Some(Value::String(s)) => match Mode::parse(s) {
            Ok(m) => Some(m),
            Err(e) => {
                problems.push(InputProblem {
                    path: "mode".into(),
                    message: e.to_string(),
                });
                None
            }
        },
        Some(other) => {
            problems.push(InputProblem {
                path: "mode".into(),
                message: format!("expected \"eye_in_hand\" or \"eye_to_hand\", got {other}"),
            });
            None
        }
    };
    let mut samples = Vec::new();
    match obj.get("samples") {
        None => problems.push(InputProblem {
            path: "samples".into(),
            message: "missing (expected an array of samples)".into(),
        }),
        Some(Value::Array(items)) => {
            for (i, item) in items.iter().enumerate() {
                let base = format!("samples[{i}]");
                let Some(fields) = item.as_object() else {
                    problems.push(InputProblem {
                        path: base,
                        message: "expected an object with base_T_flange and cam_T_target".into(),
                    });
                    continue;
                };
                for key in fields.keys() {
                    if key != "base_T_flange" && key != "cam_T_target" {
                        problems.push(InputProblem {
                            path: format!("{base}.{key}"),
                            message: "unknown field (expected base_T_flange, cam_T_target)".into(),
                        });
                    }
                }
                let mut poses = [None, None];
                for (slot, key) in ["base_T_flange", "cam_T_target"].iter().enumerate() {
                    let path = format!("{base}.{key}");
                    let Some(v) = fields.get(*key) else {
                        problems.push(InputProblem {
                            path,
                            message: "missing".into(),
                        });
                        continue;
                    };
                    if let Some(m) = read_matrix(v, &path, &mut problems) {
                        match pose_from_rows(&path, &m) {
                            Ok(p) => poses[slot] = Some(p),
                            Err(e) => problems.push(InputProblem {
                                path: path.clone(),
                                message: format!(
                                    "not a rigid transform: {}",
                                    e.to_string().trim_start_matches(&format!("{path}: "))
                                ),
                            }),
                        }
                    }
                }
                if let [Some(base_T_flange), Some(cam_T_target)] = poses {
                    samples.push(Sample {
                        base_T_flange,
                        cam_T_target,
                    });
                }
            }
            if items.len() < 3 {
                problems.push(InputProblem {
                    path: "samples".into(),
                    message: format!(
                        "need at least 3 samples (two independent motions), got {}",
                        items.len()
                    ),
                });
            }
        }
        Some(_) => problems.push(InputProblem {
            path: "samples".into(),
            message: "expected an array of samples".into(),
        }),
    }
    if problems.is_empty() {
        Ok(Dataset { mode, samples })
    } else {
        Err(CalibrationError::Input(problems))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_json_tokens_are_marked_only_outside_strings() {
        let (t, _) =
            mark_non_finite_tokens(r#"{"a": [NaN, -Infinity, 1], "b": "NaN \" Infinity"}"#);
        let v: Value = serde_json::from_str(&t).unwrap();
        assert_eq!(describe(&v["a"][0]), "NaN is not a finite number");
        assert_eq!(describe(&v["a"][1]), "-Infinity is not a finite number");
        assert_eq!(v["b"], "NaN \" Infinity");
    }
}
