//! Custom tasks: a task type written in user code, registered under a name,
//! then used in a spec as `Custom(name: "...", params: (...))` like a
//! library task (see `examples/custom_task.rs`).

use crate::resolve::Resolver;
use qpstack_core::Task;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;

/// Why a custom task could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistryError {
    /// No task is registered under the name.
    #[error("no custom task is registered under this name")]
    Unknown,
    /// The constructor refused its parameters; says why.
    #[error("{0}")]
    Invalid(String),
}

type Constructor =
    Box<dyn Fn(&ron::Value, &Resolver) -> Result<Box<dyn Task>, String> + Send + Sync>;

/// Constructors of custom tasks, by name.
#[derive(Default)]
pub struct Registry {
    tasks: BTreeMap<String, Constructor>,
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// Registers `make` under `name`: it gets the spec's `params`, already
    /// deserialised into `P`, and a [`Resolver`] for frames, groups and the
    /// world at the initial configuration.
    pub fn register<P, F>(&mut self, name: &str, make: F)
    where
        P: DeserializeOwned,
        F: Fn(P, &Resolver) -> Result<Box<dyn Task>, String> + Send + Sync + 'static,
    {
        let constructor: Constructor = Box::new(move |params, res| {
            let p: P = params
                .clone()
                .into_rust()
                .map_err(|e| format!("bad parameters: {e}"))?;
            make(p, res)
        });
        self.tasks.insert(name.to_string(), constructor);
    }

    /// The registered names.
    pub fn names(&self) -> impl Iterator<Item = &str> + Clone {
        self.tasks.keys().map(String::as_str)
    }

    pub(crate) fn make(
        &self,
        name: &str,
        params: &ron::Value,
        res: &Resolver,
    ) -> Result<Box<dyn Task>, RegistryError> {
        let make = self.tasks.get(name).ok_or(RegistryError::Unknown)?;
        make(params, res).map_err(RegistryError::Invalid)
    }
}
