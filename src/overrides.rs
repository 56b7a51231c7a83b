//! Parameters given as a JSON subset over a base set: the CLI's `--params` file over a preset's
//! parameters, and (later) the API's PATCH body over a session's.

use serde_json::{Map, Value};

use crate::sim::{SimError, SimParams};

/// Why a parameter document was refused.
#[derive(Debug, thiserror::Error)]
pub enum OverrideError {
    /// The document is not a JSON object.
    #[error("parameters must be a JSON object of field names and values")]
    NotAnObject,
    /// A field is not a parameter.
    #[error("unknown parameter {field:?}: known parameters are {known}")]
    Unknown {
        /// The unknown name.
        field: String,
        /// The parameter names, comma separated.
        known: String,
    },
    /// A field's value has the wrong type.
    #[error("{field}: {message}")]
    WrongType {
        /// The field.
        field: String,
        /// What serde expected.
        message: String,
    },
    /// The merged parameters are out of range.
    #[error(transparent)]
    Invalid(#[from] SimError),
}

impl OverrideError {
    /// The offending field, when there is one.
    pub fn field(&self) -> Option<&str> {
        match self {
            OverrideError::NotAnObject => None,
            OverrideError::Unknown { field, .. } | OverrideError::WrongType { field, .. } => {
                Some(field)
            }
            OverrideError::Invalid(e) => Some(e.field()),
        }
    }
}

/// `base` with the fields of `overrides` replaced, validated.
pub fn apply(base: &SimParams, overrides: &Value) -> Result<SimParams, OverrideError> {
    let Value::Object(fields) = overrides else {
        return Err(OverrideError::NotAnObject);
    };
    let mut merged = as_object(base);
    for (name, value) in fields {
        if !merged.contains_key(name) {
            let known: Vec<&str> = merged.keys().map(String::as_str).collect();
            return Err(OverrideError::Unknown {
                field: name.clone(),
                known: known.join(", "),
            });
        }
        // Try each field alone over the base, so a type error names its field.
        let mut single = as_object(base);
        single.insert(name.clone(), value.clone());
        serde_json::from_value::<SimParams>(Value::Object(single)).map_err(|e| {
            OverrideError::WrongType {
                field: name.clone(),
                message: e.to_string(),
            }
        })?;
        merged.insert(name.clone(), value.clone());
    }
    let params: SimParams =
        serde_json::from_value(Value::Object(merged)).map_err(|e| OverrideError::WrongType {
            field: String::new(),
            message: e.to_string(),
        })?;
    params.validate()?;
    Ok(params)
}

fn as_object(params: &SimParams) -> Map<String, Value> {
    match serde_json::to_value(params) {
        Ok(Value::Object(map)) => map,
        _ => unreachable!("SimParams serialises to a JSON object"),
    }
}
