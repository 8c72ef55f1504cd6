//! A reward-learning method: the loss ([`PreferenceLoss`]), the label filter
//! ([`LabelFilter`]), the query rule ([`QuerySelection`]) and the ensemble size, each this
//! crate's own type in its own table of a study file:
//!
//! ```toml
//! [method]
//! name = "rdpo"          # its directory on a methods axis (default: the filter's or loss's kind)
//! ensemble = 3           # default: the filter's own number (RIME 3, co-teaching 2), else 1
//! [method.loss]
//! kind = "unbiased"      # epsilon_hat absent: the cell's own ε (× method.epsilon_hat_scale)
//! [method.filter]
//! kind = "rime"
//! [method.queries]
//! kind = "disagreement"
//! pool = 10
//! ```
//!
//! A study resolves its method for each cell ([`Method::resolve`]): an assumed flip rate
//! (ε̂, co-teaching's forget rate) left out takes the cell's ε, the ensemble size its default,
//! and every parameter is checked, the error naming its key. `epsilon_hat_scale` misspecifies
//! the loss's ε̂ on purpose: the cell's ε times it (0.5: the method told half the true flip
//! rate, 2: twice it), for a loss whose `epsilon_hat` is left out.

use crate::loss::PreferenceLoss;
use crate::robust::{LabelFilter, QuerySelection};
use serde::{Deserialize, Serialize};

/// See the module documentation. `Method::default()` is the paper's: the Bradley–Terry loss,
/// every pair, uniform queries, one model.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Method {
    /// Its name on a study's methods axis, where its cells sit in `cells/ENV/NAME/…`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(
        default,
        skip_serializing_if = "PreferenceLoss::is_bt",
        deserialize_with = "only_its_keys"
    )]
    pub loss: PreferenceLoss,
    #[serde(
        default,
        skip_serializing_if = "LabelFilter::is_none",
        deserialize_with = "only_its_keys"
    )]
    pub filter: LabelFilter,
    #[serde(
        default,
        skip_serializing_if = "QuerySelection::is_uniform",
        deserialize_with = "only_its_keys"
    )]
    pub queries: QuerySelection,
    /// Members of the reward model's ensemble (absent: the filter's own number, RIME 3 and
    /// co-teaching 2, else 1; a resolved method states it when it is not 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ensemble: Option<usize>,
    /// The loss's ε̂ as this multiple of the cell's ε (absent: 1, the method told the truth):
    /// a misspecified flip rate. Only for a loss that takes ε̂ from the cell (`epsilon_hat`
    /// left out); a resolved method has ε̂ written out and no scale.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub epsilon_hat_scale: Option<f64>,
}

/// A kind-tagged table read strictly: serde's internally tagged enums let a kind without
/// parameters (`bt`, `none`, `uniform`) take any key silently, so every key given must be one
/// the value, read back, writes (a parameter of another kind is an error naming it).
fn only_its_keys<'de, D, T>(d: D) -> Result<T, D::Error>
where
    D: serde::Deserializer<'de>,
    T: serde::de::DeserializeOwned + Serialize,
{
    use serde::de::Error;
    let given = toml::Table::deserialize(d)?;
    let value: T = toml::Value::Table(given.clone())
        .try_into()
        .map_err(D::Error::custom)?;
    let written = toml::Table::try_from(&value).map_err(D::Error::custom)?;
    let kind = given.get("kind").and_then(|k| k.as_str()).unwrap_or("?");
    for key in given.keys() {
        if key != "kind" && !written.contains_key(key) {
            return Err(D::Error::custom(format!(
                "`{key}` does not apply to kind = \"{kind}\""
            )));
        }
    }
    Ok(value)
}

/// A method's parameter out of place or out of range, named by its key in `[method]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("method.{key}: {why}")]
pub struct MethodError {
    pub key: String,
    pub why: String,
}

fn error(key: impl Into<String>, why: impl Into<String>) -> MethodError {
    MethodError {
        key: key.into(),
        why: why.into(),
    }
}

impl Method {
    /// The paper's method (no name).
    pub fn is_paper(&self) -> bool {
        *self == Method::default()
    }

    /// The name it has on a methods axis: `name`, else the filter's kind, else the loss's.
    pub fn display_name(&self) -> String {
        self.name.clone().unwrap_or_else(|| match self.filter {
            LabelFilter::None => self.loss.kind().to_string(),
            f => f.kind().to_string(),
        })
    }

    /// The reward model's members: `ensemble`, else the filter's default, else 1.
    pub fn members(&self) -> usize {
        match self.filter {
            LabelFilter::CoTeaching { .. } => 2,
            LabelFilter::Rime(_) => self.ensemble.unwrap_or(3),
            LabelFilter::None => self.ensemble.unwrap_or(1),
        }
    }

    /// The method of a cell with corruption `epsilon`: assumed flip rates left out set to
    /// `epsilon`, the ensemble size stated when it is not 1, every parameter checked.
    pub fn resolve(&self, epsilon: f64) -> Result<Method, MethodError> {
        if matches!(self.filter, LabelFilter::CoTeaching { .. }) && self.ensemble.is_some() {
            return Err(error(
                "ensemble",
                "co-teaching is two models; leave `ensemble` out",
            ));
        }
        if self.ensemble == Some(0) {
            return Err(error("ensemble", "an ensemble needs at least 1 member"));
        }
        let scale = match self.epsilon_hat_scale {
            None => 1.0,
            Some(k) if !(k.is_finite() && k > 0.0) => {
                return Err(error(
                    "epsilon_hat_scale",
                    format!("{k}: a scale of the cell's ε must be a positive number"),
                ));
            }
            Some(k) if !self.loss.takes_cell_epsilon() => {
                return Err(error(
                    "epsilon_hat_scale",
                    format!(
                        "{k}: scales the ε̂ a loss takes from the cell; loss kind = \"{}\" {}",
                        self.loss.kind(),
                        if self.loss.assumes_flip_rate() {
                            "has its epsilon_hat given; leave one of the two out"
                        } else {
                            "assumes no flip rate"
                        }
                    ),
                ));
            }
            Some(k) => k,
        };
        let loss = self.loss.resolve(epsilon * scale);
        loss.validate().map_err(|e| {
            let origin = match (self.loss.takes_cell_epsilon(), self.epsilon_hat_scale) {
                (true, Some(k)) => format!(
                    " (method.epsilon_hat_scale = {k} × the cell's ε = {epsilon}; a loss's \
                     ε̂ must stay below 0.5, so this method cannot run at this ε)"
                ),
                (true, None) => {
                    format!(" (the cell's ε = {epsilon}, as method.loss.epsilon_hat is not set)")
                }
                (false, _) => String::new(),
            };
            error(
                format!("loss.{}", e.field),
                format!("{} = {}: {}{origin}", e.field, e.value, e.why),
            )
        })?;
        let filter = self.filter.resolve(epsilon);
        filter
            .validate()
            .map_err(|e| error(format!("filter.{}", e.field), e.to_string()))?;
        self.queries
            .validate()
            .map_err(|e| error(format!("queries.{}", e.field), e.to_string()))?;
        let resolved = Method {
            name: self.name.clone(),
            loss,
            filter,
            queries: self.queries,
            ensemble: None,
            epsilon_hat_scale: None,
        };
        let members = Method {
            ensemble: self.ensemble,
            ..resolved.clone()
        }
        .members();
        if !self.queries.is_uniform() && members < 2 {
            return Err(error(
                "queries",
                format!(
                    "kind = {} ranks pairs by the ensemble's disagreement; it needs \
                     method.ensemble ≥ 2 (it is {members})",
                    self.queries.kind()
                ),
            ));
        }
        Ok(Method {
            ensemble: (members != 1).then_some(members),
            ..resolved
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robust::RimeConfig;

    fn parse(text: &str) -> Method {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn each_setting_is_its_own_table_and_flip_rates_default_to_the_cells() {
        let m = parse("name = \"r\"\nloss = { kind = \"unbiased\" }\n");
        assert!(m.loss.takes_cell_epsilon());
        let r = m.resolve(0.2).unwrap();
        assert_eq!(r.loss, PreferenceLoss::Unbiased { epsilon_hat: 0.2 });
        assert_eq!((r.name.as_deref(), r.ensemble), (Some("r"), None));
        let given = parse("loss = { kind = \"unbiased\", epsilon_hat = 0.1 }").resolve(0.4);
        assert_eq!(
            given.unwrap().loss,
            PreferenceLoss::Unbiased { epsilon_hat: 0.1 }
        );
        let rime = parse("filter = { kind = \"rime\" }").resolve(0.0).unwrap();
        assert_eq!(rime.filter, LabelFilter::Rime(RimeConfig::default()));
        assert_eq!((rime.ensemble, rime.members()), (Some(3), 3));
        let co = parse("filter = { kind = \"co_teaching\" }")
            .resolve(0.3)
            .unwrap();
        assert_eq!(
            co.filter,
            LabelFilter::CoTeaching {
                forget_rate: 0.3,
                warmup: 10
            }
        );
        let q = parse("ensemble = 3\nqueries = { kind = \"entropy\" }").resolve(0.0);
        assert_eq!(q.unwrap().queries, QuerySelection::Entropy { pool: 10 });
        assert!(Method::default().resolve(0.2).unwrap().is_paper());
        // A resolved method writes every value, and reads back as itself.
        let text = toml::to_string(&rime).unwrap();
        assert_eq!(parse(&text), rime);
        let text = toml::to_string(&co).unwrap();
        assert!(text.contains("forget_rate = 0.3"), "{text}");
    }

    #[test]
    fn a_scale_misspecifies_the_flip_rate_and_the_resolved_method_writes_it_out() {
        let half = parse("loss = { kind = \"unbiased\" }\nepsilon_hat_scale = 0.5");
        let r = half.resolve(0.4).unwrap();
        assert_eq!(r.loss, PreferenceLoss::Unbiased { epsilon_hat: 0.2 });
        assert_eq!(r.epsilon_hat_scale, None);
        let text = toml::to_string(&r).unwrap();
        assert!(
            !text.contains("scale") && text.contains("epsilon_hat = 0.2"),
            "{text}"
        );
        let twice = parse("loss = { kind = \"conservative\" }\nepsilon_hat_scale = 2.0");
        assert_eq!(
            twice.resolve(0.2).unwrap().loss,
            PreferenceLoss::Conservative { epsilon_hat: 0.4 }
        );
        assert_eq!(
            twice.resolve(0.0).unwrap().loss,
            PreferenceLoss::Conservative { epsilon_hat: 0.0 }
        );
        // Twice 0.4 is 0.8: past what the loss can take, refused with the scale named.
        let e = twice.resolve(0.4).unwrap_err().to_string();
        assert!(
            e.starts_with("method.loss.epsilon_hat") && e.contains("epsilon_hat_scale = 2"),
            "{e}"
        );
    }

    #[test]
    fn a_scale_without_a_cell_flip_rate_to_scale_is_refused() {
        let err = |text: &str| parse(text).resolve(0.2).unwrap_err().to_string();
        let e = err("epsilon_hat_scale = 2.0");
        assert!(
            e.starts_with("method.epsilon_hat_scale") && e.contains("\"bt\" assumes no flip rate"),
            "{e}"
        );
        let e = err("loss = { kind = \"unbiased\", epsilon_hat = 0.1 }\nepsilon_hat_scale = 2.0");
        assert!(e.contains("has its epsilon_hat given"), "{e}");
        for bad in ["0.0", "-1.0", "nan"] {
            let e = err(&format!(
                "loss = {{ kind = \"unbiased\" }}\nepsilon_hat_scale = {bad}"
            ));
            assert!(
                e.starts_with("method.epsilon_hat_scale") && e.contains("positive"),
                "{e}"
            );
        }
    }

    #[test]
    fn bad_methods_name_their_key() {
        let err = |text: &str, epsilon: f64| parse(text).resolve(epsilon).unwrap_err().to_string();
        let e = err("loss = { kind = \"unbiased\" }", 0.5);
        assert!(
            e.starts_with("method.loss.epsilon_hat") && e.contains("cell's ε = 0.5"),
            "{e}"
        );
        let e = err("filter = { kind = \"co_teaching\" }\nensemble = 3", 0.2);
        assert!(
            e.starts_with("method.ensemble") && e.contains("two models"),
            "{e}"
        );
        let e = err("queries = { kind = \"disagreement\" }", 0.2);
        assert!(e.starts_with("method.queries") && e.contains("≥ 2"), "{e}");
        let e = err("ensemble = 0", 0.2);
        assert!(e.starts_with("method.ensemble"), "{e}");
        let e = err("filter = { kind = \"rime\", tau = 2.0 }", 0.2);
        assert!(e.starts_with("method.filter.tau"), "{e}");
        // A key of another kind is refused by the table itself.
        let e = toml::from_str::<Method>("loss = { kind = \"bt\", margin = 0.1 }").unwrap_err();
        assert!(e.to_string().contains("margin"), "{e}");
    }
}
