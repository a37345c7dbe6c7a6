//! DDS Security from an SROS2 keystore, chosen the way rcl chooses it.
//!
//! - `ROS_SECURITY_ENABLE=true` (exactly `true`, as rcl compares) turns it on;
//!   anything else leaves the node unsecured.
//! - `ROS_SECURITY_STRATEGY=Enforce` (exactly) refuses to start without a complete
//!   enclave; anything else is Permissive: a missing enclave runs unsecured, with
//!   a warning.
//! - `ROS_SECURITY_KEYSTORE` is the keystore; the enclave is
//!   `ROS_SECURITY_ENCLAVE_OVERRIDE` if set, else `--ros-args --enclave` (`-e`),
//!   else `/`. Its files are in `<keystore>/enclaves/<enclave>/`:
//!   [`ENCLAVE_FILES`], the names rmw_dds_common looks for.
//!
//! Whether the files are *valid* (signatures, subject names, expiry) is RustDDS's
//! business when it builds the participant; a refusal there is a
//! [`crate::ros::dds::DdsError`] and stops the node in either strategy, as a
//! refused participant does in rmw.
//!
//! Security needs the crate's `security` feature (RustDDS's plugins pull
//! OpenSSL); without it, Enforce refuses and Permissive warns.

use std::path::{Path, PathBuf};
use thiserror::Error;

/// The files of an enclave, as rmw_dds_common names them (`crl.pem` is optional
/// there and not supported by RustDDS 0.15).
pub const ENCLAVE_FILES: [&str; 6] = [
    "identity_ca.cert.pem",
    "cert.pem",
    "key.pem",
    "permissions_ca.cert.pem",
    "governance.p7s",
    "permissions.p7s",
];

/// True when this build carries RustDDS's security plugins.
pub const BUILT_WITH_SECURITY: bool = cfg!(feature = "security");

/// `ROS_SECURITY_STRATEGY`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SecurityStrategy {
    /// `Enforce`: no complete enclave, no node.
    Enforce,
    /// Anything else: a missing enclave runs unsecured, with a warning.
    Permissive,
}

/// The `ROS_SECURITY_*` environment, read but not yet checked against the disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SecurityEnv {
    /// `ROS_SECURITY_ENABLE=true`.
    pub enable: bool,
    /// `ROS_SECURITY_STRATEGY`.
    pub strategy: SecurityStrategy,
    /// `ROS_SECURITY_KEYSTORE` (unset or empty: `None`).
    pub keystore: Option<PathBuf>,
    /// `ROS_SECURITY_ENCLAVE_OVERRIDE` (unset or empty: `None`).
    pub enclave_override: Option<String>,
}

impl SecurityEnv {
    /// Security off.
    pub fn disabled() -> Self {
        Self {
            enable: false,
            strategy: SecurityStrategy::Permissive,
            keystore: None,
            enclave_override: None,
        }
    }
}

/// What the node's participant will be built with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SecurityPlan {
    /// `ROS_SECURITY_ENABLE` is not `true`.
    Off,
    /// Secured with the files of `dir`.
    Enclave {
        /// The enclave's name (`/formation/leader`).
        enclave: String,
        /// `<keystore>/enclaves/<enclave>`.
        dir: PathBuf,
    },
    /// Permissive and no usable enclave: unsecured, and the node says why.
    Unsecured {
        /// What the node logs as a warning.
        warning: String,
    },
}

/// Why a node with `ROS_SECURITY_STRATEGY=Enforce` refuses to start.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SecurityError {
    /// `ROS_SECURITY_KEYSTORE` is unset or empty.
    #[error(
        "SECURITY ERROR: ROS_SECURITY_ENABLE=true and ROS_SECURITY_STRATEGY=Enforce, \
         but ROS_SECURITY_KEYSTORE is not set"
    )]
    NoKeystore,
    /// The enclave's name is not absolute or has empty or `..` segments.
    #[error("SECURITY ERROR: bad enclave name '{enclave}': {reason}")]
    BadEnclave {
        /// The name given.
        enclave: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// No folder for the enclave in the keystore.
    #[error(
        "SECURITY ERROR: unable to find a folder matching the enclave name '{enclave}' \
         in '{}' (ROS_SECURITY_STRATEGY=Enforce)", .keystore.display()
    )]
    NoEnclave {
        /// The enclave looked for.
        enclave: String,
        /// The keystore looked in.
        keystore: PathBuf,
    },
    /// The enclave's folder lacks files.
    #[error(
        "SECURITY ERROR: enclave '{}' lacks {} (ROS_SECURITY_STRATEGY=Enforce)",
        .dir.display(), .missing.join(", ")
    )]
    MissingFiles {
        /// The enclave's folder.
        dir: PathBuf,
        /// The files it lacks.
        missing: Vec<String>,
    },
    /// Built without the `security` feature.
    #[error(
        "SECURITY ERROR: ROS_SECURITY_ENABLE=true and ROS_SECURITY_STRATEGY=Enforce, \
         but this build has no DDS Security (rebuild with `--features security`)"
    )]
    NotBuilt,
}

/// Reads the four variables (`None`: unset; the nodes read them with
/// [`crate::ros_args::env_text`], which refuses a value that is not UTF-8).
pub fn security_from_env(
    enable: Option<&str>,
    strategy: Option<&str>,
    keystore: Option<&str>,
    enclave_override: Option<&str>,
) -> SecurityEnv {
    let non_empty = |v: Option<&str>| v.filter(|s| !s.is_empty()).map(str::to_owned);
    SecurityEnv {
        enable: enable == Some("true"),
        strategy: if strategy == Some("Enforce") {
            SecurityStrategy::Enforce
        } else {
            SecurityStrategy::Permissive
        },
        keystore: non_empty(keystore).map(PathBuf::from),
        enclave_override: non_empty(enclave_override),
    }
}

/// Chooses the enclave and checks that its files are there. `enclave_arg` is
/// `--enclave`; `built_with_security` is [`BUILT_WITH_SECURITY`] (a parameter so
/// that both builds' answers can be tested).
pub fn plan_security(
    env: &SecurityEnv,
    enclave_arg: Option<&str>,
    built_with_security: bool,
) -> Result<SecurityPlan, SecurityError> {
    if !env.enable {
        return Ok(SecurityPlan::Off);
    }
    match find_enclave(env, enclave_arg, built_with_security) {
        Ok((enclave, dir)) => Ok(SecurityPlan::Enclave { enclave, dir }),
        Err(e) if env.strategy == SecurityStrategy::Enforce => Err(e),
        Err(e) => Ok(SecurityPlan::Unsecured {
            warning: format!(
                "{} — ROS_SECURITY_STRATEGY is Permissive: running WITHOUT DDS Security",
                e.to_string()
                    .replace(" (ROS_SECURITY_STRATEGY=Enforce)", "")
            ),
        }),
    }
}

fn find_enclave(
    env: &SecurityEnv,
    enclave_arg: Option<&str>,
    built_with_security: bool,
) -> Result<(String, PathBuf), SecurityError> {
    if !built_with_security {
        return Err(SecurityError::NotBuilt);
    }
    let keystore = env.keystore.as_ref().ok_or(SecurityError::NoKeystore)?;
    let enclave = env
        .enclave_override
        .as_deref()
        .or(enclave_arg)
        .unwrap_or("/")
        .to_owned();
    let dir = enclave_dir(keystore, &enclave)?;
    if !dir.is_dir() {
        return Err(SecurityError::NoEnclave {
            enclave,
            keystore: keystore.clone(),
        });
    }
    let missing: Vec<String> = ENCLAVE_FILES
        .iter()
        .filter(|f| !dir.join(f).is_file())
        .map(|f| (*f).to_owned())
        .collect();
    if !missing.is_empty() {
        return Err(SecurityError::MissingFiles { dir, missing });
    }
    Ok((enclave, dir))
}

/// `<keystore>/enclaves/<enclave>`, refusing names that would leave `enclaves/`.
pub fn enclave_dir(keystore: &Path, enclave: &str) -> Result<PathBuf, SecurityError> {
    let bad = |reason| SecurityError::BadEnclave {
        enclave: enclave.to_owned(),
        reason,
    };
    let rest = enclave
        .strip_prefix('/')
        .ok_or_else(|| bad("not absolute"))?;
    let mut dir = keystore.join("enclaves");
    if rest.is_empty() {
        return Ok(dir);
    }
    for segment in rest.split('/') {
        if segment.is_empty() || segment == "." || segment == ".." {
            return Err(bad("empty, '.' or '..' segment"));
        }
        dir.push(segment);
    }
    Ok(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn enclave_with(files: &[&str]) -> tempdir::Dir {
        let d = tempdir::Dir::new();
        let dir = d.path().join("enclaves/formation/leader");
        std::fs::create_dir_all(&dir).unwrap();
        for f in files {
            std::fs::write(dir.join(f), "x").unwrap();
        }
        d
    }

    mod tempdir {
        /// A fresh directory under the system's temporary directory, removed on drop.
        pub struct Dir(std::path::PathBuf);
        impl Dir {
            pub fn new() -> Self {
                use std::sync::atomic::{AtomicU32, Ordering};
                static N: AtomicU32 = AtomicU32::new(0);
                let p = std::env::temp_dir().join(format!(
                    "fk-security-{}-{}",
                    std::process::id(),
                    N.fetch_add(1, Ordering::Relaxed)
                ));
                std::fs::create_dir_all(&p).unwrap();
                Self(p)
            }
            pub fn path(&self) -> &std::path::Path {
                &self.0
            }
        }
        impl Drop for Dir {
            fn drop(&mut self) {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    fn env(strategy: &str, keystore: &Path) -> SecurityEnv {
        security_from_env(
            Some("true"),
            Some(strategy),
            Some(keystore.to_str().unwrap()),
            None,
        )
    }

    #[test]
    fn only_exactly_true_enables_and_only_exactly_enforce_enforces() {
        for v in ["TRUE", "1", "yes", ""] {
            assert!(!security_from_env(Some(v), None, None, None).enable, "{v}");
        }
        assert!(security_from_env(Some("true"), None, None, None).enable);
        for v in ["enforce", "ENFORCE", "Permissive", ""] {
            assert_eq!(
                security_from_env(None, Some(v), None, None).strategy,
                SecurityStrategy::Permissive,
                "{v}"
            );
        }
        assert_eq!(
            security_from_env(None, Some("Enforce"), Some(""), Some("")),
            SecurityEnv {
                enable: false,
                strategy: SecurityStrategy::Enforce,
                keystore: None,
                enclave_override: None,
            }
        );
    }

    #[test]
    fn off_unless_enabled_even_with_a_keystore() {
        let mut e = env("Enforce", Path::new("/nonexistent"));
        e.enable = false;
        assert_eq!(plan_security(&e, None, true), Ok(SecurityPlan::Off));
    }

    #[test]
    fn a_complete_enclave_is_used_override_before_argument() {
        let d = enclave_with(&ENCLAVE_FILES);
        let e = env("Enforce", d.path());
        let expected = SecurityPlan::Enclave {
            enclave: "/formation/leader".into(),
            dir: d.path().join("enclaves/formation/leader"),
        };
        assert_eq!(
            plan_security(&e, Some("/formation/leader"), true),
            Ok(expected.clone())
        );
        let mut o = e.clone();
        o.enclave_override = Some("/formation/leader".into());
        assert_eq!(plan_security(&o, Some("/elsewhere"), true), Ok(expected));
        // The default enclave is "/": the keystore's enclaves/ folder itself.
        assert!(matches!(
            plan_security(&e, None, true),
            Err(SecurityError::MissingFiles { .. })
        ));
    }

    #[test]
    fn enforce_refuses_what_permissive_runs_unsecured() {
        let d = enclave_with(&ENCLAVE_FILES[..4]);
        let enforce = env("Enforce", d.path());
        let permissive = env("Permissive", d.path());
        let leader = Some("/formation/leader");
        assert_eq!(
            plan_security(&enforce, leader, true),
            Err(SecurityError::MissingFiles {
                dir: d.path().join("enclaves/formation/leader"),
                missing: vec!["governance.p7s".into(), "permissions.p7s".into()],
            })
        );
        let Ok(SecurityPlan::Unsecured { warning }) = plan_security(&permissive, leader, true)
        else {
            panic!("permissive runs unsecured");
        };
        assert!(
            warning.contains("governance.p7s") && warning.contains("WITHOUT"),
            "{warning}"
        );
        assert!(matches!(
            plan_security(&enforce, Some("/formation/fake"), true),
            Err(SecurityError::NoEnclave { .. })
        ));
        let mut no_keystore = enforce.clone();
        no_keystore.keystore = None;
        assert_eq!(
            plan_security(&no_keystore, leader, true),
            Err(SecurityError::NoKeystore)
        );
        assert_eq!(
            plan_security(&enforce, leader, false),
            Err(SecurityError::NotBuilt)
        );
        assert!(matches!(
            plan_security(&permissive, leader, false),
            Ok(SecurityPlan::Unsecured { .. })
        ));
    }

    #[test]
    fn enclave_names_cannot_leave_the_keystore() {
        let k = Path::new("/ks");
        assert_eq!(enclave_dir(k, "/"), Ok(PathBuf::from("/ks/enclaves")));
        assert_eq!(
            enclave_dir(k, "/a/b"),
            Ok(PathBuf::from("/ks/enclaves/a/b"))
        );
        for bad in ["a/b", "/a/../../etc", "/a//b", "/a/./b", "/a/"] {
            assert!(
                matches!(enclave_dir(k, bad), Err(SecurityError::BadEnclave { .. })),
                "{bad}"
            );
        }
    }
}
