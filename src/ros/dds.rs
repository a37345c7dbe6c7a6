//! The DDS context every node runs on, configured from the environment as a ROS 2
//! Jazzy node configures itself.
//!
//! - `ROS_DOMAIN_ID` picks the DDS domain.
//! - `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` restricts RustDDS to 127.0.0.1:
//!   multicast and discovery advertisements use the loopback interface only,
//!   and the sender drops any datagram to an address off this host (the vendored
//!   RustDDS, vendor/rustdds/PATCHED.md), so nothing leaves the machine even
//!   when another host's participant is heard. `OFF` is treated the same way (RustDDS cannot
//!   disable discovery altogether; loopback-only is the closest safe reading),
//!   with a warning. `SUBNET` and `SYSTEM_DEFAULT` use every interface.
//! - `ROS_STATIC_PEERS` needs unicast discovery locators that RustDDS 0.15 does not
//!   expose; the peers are reported, with a warning, and not contacted.
//!
//! - `ROS_SECURITY_*` (see `crate::ros::security`) secures the participant with
//!   RustDDS's built-in DDS Security plugins and an SROS2 enclave.
//!
//! This module knows nothing about the formation: it only builds contexts.

use crate::ros::security::SecurityPlan;
use crate::ros_args::{Discovery, DiscoveryRange};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::Context;
use std::net::{IpAddr, Ipv4Addr};
use thiserror::Error;

/// Why a context could not be created.
#[derive(Debug, Error)]
pub enum DdsError {
    /// RustDDS refused to create the participant.
    #[error("cannot create the DDS participant on domain {domain_id}: {message}")]
    Participant {
        /// The domain asked for.
        domain_id: u16,
        /// RustDDS's reason.
        message: String,
    },
    /// An enclave was given to a build without the `security` feature.
    #[error("enclave '{}' given, but this build has no DDS Security (rebuild with `--features security`)", .dir.display())]
    SecurityNotBuilt {
        /// The enclave's folder.
        dir: std::path::PathBuf,
    },
}

/// What creating the context had to say (for the node's log once it exists).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ContextNotes {
    /// Warnings about settings RustDDS cannot honour exactly.
    pub warnings: Vec<String>,
    /// The interfaces DDS is restricted to (`None`: all).
    pub only_networks: Option<Vec<IpAddr>>,
}

/// The interfaces a discovery setting allows, and what cannot be honoured.
pub fn plan_networks(discovery: &Discovery) -> ContextNotes {
    let mut notes = ContextNotes {
        warnings: discovery.warnings.clone(),
        ..ContextNotes::default()
    };
    match discovery.range {
        DiscoveryRange::Localhost => {
            notes.only_networks = Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]);
        }
        DiscoveryRange::Off => {
            notes.only_networks = Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]);
            notes.warnings.push(
                "ROS_AUTOMATIC_DISCOVERY_RANGE=OFF: RustDDS cannot disable discovery; \
                 restricting it to 127.0.0.1 instead"
                    .into(),
            );
        }
        DiscoveryRange::Subnet | DiscoveryRange::SystemDefault => {}
    }
    if !discovery.static_peers.is_empty() {
        notes.warnings.push(format!(
            "ROS_STATIC_PEERS={} is not supported by RustDDS 0.15 (no unicast discovery \
             locators); these peers are not contacted",
            discovery.static_peers.join(";")
        ));
    }
    notes
}

/// Creates the context for `domain_id` with the discovery restrictions applied
/// (unsecured).
pub fn create_context(
    domain_id: u16,
    discovery: &Discovery,
) -> Result<(Context, ContextNotes), DdsError> {
    create_secured_context(domain_id, discovery, &SecurityPlan::Off)
}

/// Creates the context for `domain_id` with the discovery restrictions applied
/// and, for [`SecurityPlan::Enclave`], DDS Security configured from the enclave's
/// files. RustDDS checks the files here (certificate chain, signatures of the
/// governance and permissions documents, our subject's grant); a refusal is
/// [`DdsError::Participant`].
pub fn create_secured_context(
    domain_id: u16,
    discovery: &Discovery,
    security: &SecurityPlan,
) -> Result<(Context, ContextNotes), DdsError> {
    let mut notes = plan_networks(discovery);
    let mut builder = DomainParticipantBuilder::new(domain_id);
    if let Some(networks) = &notes.only_networks {
        builder = builder.with_only_networks(networks.iter().copied());
    }
    match security {
        SecurityPlan::Off => {}
        SecurityPlan::Unsecured { warning } => notes.warnings.push(warning.clone()),
        SecurityPlan::Enclave { dir, .. } => builder = with_security(builder, dir)?,
    }
    let participant = builder.build().map_err(|e| DdsError::Participant {
        domain_id,
        message: e.to_string(),
    })?;
    let context =
        Context::from_domain_participant(participant).map_err(|e| DdsError::Participant {
            domain_id,
            message: e.to_string(),
        })?;
    Ok((context, notes))
}

#[cfg(feature = "security")]
fn with_security(
    builder: DomainParticipantBuilder,
    dir: &std::path::Path,
) -> Result<DomainParticipantBuilder, DdsError> {
    use ros2_client::dds::rustdds::DomainParticipantSecurityConfigFiles;
    // SROS2 keys are not password-protected (RustDDS 0.15 cannot decrypt them
    // anyway); the names are rmw_dds_common's.
    Ok(builder.builtin_security(
        DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, String::new()),
    ))
}

#[cfg(not(feature = "security"))]
fn with_security(
    _builder: DomainParticipantBuilder,
    dir: &std::path::Path,
) -> Result<DomainParticipantBuilder, DdsError> {
    Err(DdsError::SecurityNotBuilt {
        dir: dir.to_path_buf(),
    })
}
