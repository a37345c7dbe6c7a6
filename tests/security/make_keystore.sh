#!/usr/bin/env bash
# Creates an SROS2-layout test keystore with openssl, for tests/security.rs and
# for trying DDS Security by hand (launch_notes.md, "DDS Security (SROS2)").
#
#   bash tests/security/make_keystore.sh KEYSTORE [DOMAIN_ID]
#
# KEYSTORE is created (or emptied) and filled like `ros2 security
# create_keystore` + `create_enclave` fill one:
#   public/{identity_ca,permissions_ca}.cert.pem   the two CAs (ECDSA P-256)
#   private/{identity_ca,permissions_ca}.key.pem   their keys
#   enclaves/governance.{xml,p7s}                  one governance for the domain
#   enclaves/<enclave>/{identity_ca.cert.pem, cert.pem, key.pem,
#       permissions_ca.cert.pem, governance.p7s, permissions.xml, permissions.p7s}
# Enclaves (subject CN = the enclave name, as SROS2 makes them):
#   /formation/leader    leader_assignment_node
#   /formation/fake      fake_formation_node
#   /formation/uav       follower_node, trajectory_node, uav_nodes (any UAV)
#   /formation/tester    the tests' own monitor: everything
#   /intruder/other      valid identity, permissions for rt/other only (and
#                        what every ROS 2 node needs)
# and, for the forged-permissions test, a rogue permissions CA:
#   rogue/permissions_ca.{cert,key}.pem, and enclaves/intruder/forged, whose
#   identity is signed by our identity CA but whose governance and permissions
#   (granting everything) are signed by the rogue CA.
# Test keys only: nothing here is protected by a password.
set -euo pipefail

ks=${1:?usage: make_keystore.sh KEYSTORE [DOMAIN_ID]}
domain=${2:-0}
days=3650
rm -rf "$ks"
mkdir -p "$ks/public" "$ks/private" "$ks/enclaves" "$ks/rogue"
ks=$(cd "$ks" && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# A self-signed ECDSA P-256 CA: ca NAME CN DIR
ca() {
    openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes \
        -sha256 -days "$days" -subj "/CN=$2" \
        -addext basicConstraints=critical,CA:true \
        -keyout "$3/$1.key.pem" -out "$3/$1.cert.pem" 2>/dev/null
}
ca identity_ca sros2testCA "$ks/private"
ca permissions_ca sros2testCA "$ks/private"
mv "$ks/private/identity_ca.cert.pem" "$ks/private/permissions_ca.cert.pem" "$ks/public/"
ca permissions_ca rogueCA "$ks/rogue"

# S/MIME signature of an XML document: sign IN OUT CA_CERT CA_KEY
sign() {
    openssl smime -sign -text -in "$1" -out "$2" -signer "$3" -inkey "$4"
}

now=$(date -u -d "-1 day" +%Y-%m-%dT%H:%M:%S)
later=$(date -u -d "+$days days" +%Y-%m-%dT%H:%M:%S)

# SROS2's default governance: no unauthenticated participants, discovery and
# liveliness encrypted, RTPS messages signed, every topic access-controlled and
# encrypted. The kinds can be overridden (NONE, SIGN, ENCRYPT) with
# DISCOVERY_PROTECTION, LIVELINESS_PROTECTION, RTPS_PROTECTION and, per topic,
# METADATA_PROTECTION (the whole DATA submessage) and DATA_PROTECTION (the
# payload only; with RustDDS 0.15.1 see docs/security.md on padding).
governance() {
    cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>230</max></id_range></domains>
      <allow_unauthenticated_participants>$1</allow_unauthenticated_participants>
      <enable_join_access_control>$2</enable_join_access_control>
      <discovery_protection_kind>${DISCOVERY_PROTECTION:-ENCRYPT}</discovery_protection_kind>
      <liveliness_protection_kind>${LIVELINESS_PROTECTION:-ENCRYPT}</liveliness_protection_kind>
      <rtps_protection_kind>${RTPS_PROTECTION:-SIGN}</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>$2</enable_read_access_control>
          <enable_write_access_control>$2</enable_write_access_control>
          <metadata_protection_kind>${METADATA_PROTECTION:-ENCRYPT}</metadata_protection_kind>
          <data_protection_kind>${DATA_PROTECTION:-ENCRYPT}</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
}
governance false true >"$ks/enclaves/governance.xml"
sign "$ks/enclaves/governance.xml" "$ks/enclaves/governance.p7s" \
    "$ks/public/permissions_ca.cert.pem" "$ks/private/permissions_ca.key.pem"

# What every ROS 2 node of ours needs besides its own topics: the ROS graph
# topic, /rosout, /parameter_events, /clock (the spinner's use_sim_time) and
# its parameter services.
common_pub="ros_discovery_info rt/rosout rt/parameter_events rr/* rq/*"
common_sub="ros_discovery_info rt/parameter_events rt/clock rq/* rr/*"

# topics WORD...: <topic> elements
topics() {
    for t in "$@"; do printf '          <topic>%s</topic>\n' "$t"; done
}

# permissions ENCLAVE "PUBLISH TOPICS" "SUBSCRIBE TOPICS"
permissions() {
    # shellcheck disable=SC2086
    cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$1">
      <subject_name>CN=$1</subject_name>
      <validity>
        <not_before>$now</not_before>
        <not_after>$later</not_after>
      </validity>
      <allow_rule>
        <domains><id>$domain</id></domains>
        <publish>
          <topics>
$(topics $2)
          </topics>
        </publish>
        <subscribe>
          <topics>
$(topics $3)
          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
}

# enclave NAME "PUBLISH" "SUBSCRIBE" [PERMISSIONS_CA_DIR]: key, certificate
# signed by our identity CA, permissions signed by the permissions CA in
# PERMISSIONS_CA_DIR (ours: public/ + private/; rogue: rogue/).
enclave() {
    local name=$1 dir="$ks/enclaves$1" pca_cert pca_key
    if [ -n "${4:-}" ]; then
        pca_cert="$4/permissions_ca.cert.pem" pca_key="$4/permissions_ca.key.pem"
    else
        pca_cert="$ks/public/permissions_ca.cert.pem" pca_key="$ks/private/permissions_ca.key.pem"
    fi
    mkdir -p "$dir"
    # openssl's -subj separates fields with '/': the enclave's slashes are escaped.
    openssl req -new -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -sha256 \
        -subj "/CN=${name//\//\\/}" -keyout "$dir/key.pem" -out "$tmp/req.pem" 2>/dev/null
    openssl x509 -req -in "$tmp/req.pem" -sha256 -days "$days" \
        -CA "$ks/public/identity_ca.cert.pem" -CAkey "$ks/private/identity_ca.key.pem" \
        -set_serial "0x$(openssl rand -hex 8)" -out "$dir/cert.pem" 2>/dev/null
    cp "$ks/public/identity_ca.cert.pem" "$dir/identity_ca.cert.pem"
    cp "$pca_cert" "$dir/permissions_ca.cert.pem"
    if [ -n "${4:-}" ]; then
        governance true false >"$dir/governance.xml"
        sign "$dir/governance.xml" "$dir/governance.p7s" "$pca_cert" "$pca_key"
    else
        cp "$ks/enclaves/governance.p7s" "$dir/governance.p7s"
    fi
    permissions "$name" "$2" "$3" >"$dir/permissions.xml"
    sign "$dir/permissions.xml" "$dir/permissions.p7s" "$pca_cert" "$pca_key"
}

enclave /formation/leader \
    "$common_pub rt/formation/leaders rt/formation/cluster_*/leaders rt/formation/markers rt/formation/fix_poses" \
    "$common_sub rt/fy*/bearings rt/fy*/target rt/formation/fixes"
enclave /formation/fake \
    "$common_pub rt/fy*/bearings rt/formation/truth" \
    "$common_sub rt/formation/leaders rt/formation/fixes rt/fy*/setpoint"
enclave /formation/uav \
    "$common_pub rt/formation/fixes rt/fy*/target rt/fy*/setpoint rt/fy*/planned_path rt/fy*/setpoint_pose rt/fy*/fmu/in/*" \
    "$common_sub rt/formation/leaders rt/formation/cluster_*/leaders rt/fy*/bearings rt/fy*/target rt/fy*/planned_path"
enclave /formation/tester "$common_pub rt/*" "$common_sub rt/*"
enclave /intruder/other "$common_pub rt/other" "$common_sub rt/other"
enclave /intruder/forged "$common_pub rt/*" "$common_sub rt/*" "$ks/rogue"
echo "keystore: $ks"
