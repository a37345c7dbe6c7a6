//! The two manifests describe one package: `package.xml` (ROS 2) and `Cargo.toml`
//! (Cargo) must agree on name, version, licence and maintainer, or a colcon build
//! and a cargo build would ship different things under one name.

const PACKAGE_XML: &str = include_str!("../package.xml");

/// The text of the first `<tag ...>text</tag>` element.
fn element<'a>(xml: &'a str, tag: &str) -> Option<(&'a str, &'a str)> {
    let open = format!("<{tag}");
    let start = xml.find(&open)?;
    let rest = &xml[start + open.len()..];
    let gt = rest.find('>')?;
    let attrs = &rest[..gt];
    let body = &rest[gt + 1..];
    let end = body.find(&format!("</{tag}>"))?;
    Some((attrs, body[..end].trim()))
}

#[test]
fn package_xml_is_format_3_with_ament_cargo_build_type() {
    assert!(PACKAGE_XML.contains("<package format=\"3\">"));
    assert_eq!(
        element(PACKAGE_XML, "build_type").map(|e| e.1),
        Some("ament_cargo")
    );
}

#[test]
fn name_version_and_licence_agree_with_cargo_toml() {
    assert_eq!(
        element(PACKAGE_XML, "name").map(|e| e.1),
        Some(env!("CARGO_PKG_NAME"))
    );
    assert_eq!(
        element(PACKAGE_XML, "version").map(|e| e.1),
        Some(env!("CARGO_PKG_VERSION"))
    );
    assert_eq!(
        element(PACKAGE_XML, "license").map(|e| e.1),
        Some(env!("CARGO_PKG_LICENSE"))
    );
}

#[test]
fn maintainer_agrees_with_cargo_authors() {
    let (attrs, name) = element(PACKAGE_XML, "maintainer").expect("a maintainer element");
    let email = attrs
        .split("email=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("a maintainer email");
    let authors = env!("CARGO_PKG_AUTHORS");
    assert_eq!(
        authors,
        format!("{name} <{email}>"),
        "Cargo.toml authors vs package.xml maintainer"
    );
}

#[test]
fn crate_name_is_a_valid_ros_package_name() {
    let name = env!("CARGO_PKG_NAME");
    assert!(name.chars().next().is_some_and(|c| c.is_ascii_lowercase()));
    assert!(name
        .chars()
        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_'));
    assert!(!name.contains("__"));
}
