//! SR content items (PS3.3 C.17.3): coded concepts and the items of a
//! measurement report's content tree (CONTAINER, TEXT, CODE, UIDREF, NUM,
//! IMAGE), each an item of its parent's Content Sequence.

use dicom_core::VR;
use dicom_dictionary_std::tags;
use dicom_object::InMemDicomObject;

use super::{Element, object, sequence, text};

/// A coded concept: (code value, coding scheme designator, code meaning).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Code {
    pub value: &'static str,
    pub scheme: &'static str,
    pub meaning: &'static str,
}

impl Code {
    pub const fn new(value: &'static str, scheme: &'static str, meaning: &'static str) -> Self {
        Self { value, scheme, meaning }
    }

    /// The code as a sequence item (the basic code attributes, C.8.2).
    pub fn item(&self) -> InMemDicomObject {
        object([
            text(tags::CODE_VALUE, VR::SH, self.value),
            text(tags::CODING_SCHEME_DESIGNATOR, VR::SH, self.scheme),
            text(tags::CODE_MEANING, VR::LO, self.meaning),
        ])
    }

    /// A code sequence element of this one code.
    pub fn sequence(&self, tag: dicom_core::Tag) -> Element {
        sequence(tag, vec![self.item()])
    }
}

/// How a content item relates to its parent (C.17.3.2.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rel {
    Contains,
    HasObsContext,
    HasConceptMod,
    InferredFrom,
}

impl Rel {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Contains => "CONTAINS",
            Self::HasObsContext => "HAS OBS CONTEXT",
            Self::HasConceptMod => "HAS CONCEPT MOD",
            Self::InferredFrom => "INFERRED FROM",
        }
    }
}

/// An item of value type `value_type` named by `concept` (none: unnamed, as
/// an IMAGE may be).
fn item(rel: Rel, value_type: &str, concept: Option<&Code>) -> InMemDicomObject {
    let mut o = object([
        text(tags::RELATIONSHIP_TYPE, VR::CS, rel.as_str()),
        text(tags::VALUE_TYPE, VR::CS, value_type),
    ]);
    if let Some(c) = concept {
        o.put(c.sequence(tags::CONCEPT_NAME_CODE_SEQUENCE));
    }
    o
}

/// Adds `children` as the Content Sequence of `parent` (nothing when empty).
pub fn with_children(
    mut parent: InMemDicomObject,
    children: Vec<InMemDicomObject>,
) -> InMemDicomObject {
    if !children.is_empty() {
        parent.put(sequence(tags::CONTENT_SEQUENCE, children));
    }
    parent
}

/// A CONTAINER of `children`, their content separate.
pub fn container(rel: Rel, concept: &Code, children: Vec<InMemDicomObject>) -> InMemDicomObject {
    let mut o = item(rel, "CONTAINER", Some(concept));
    o.put(text(tags::CONTINUITY_OF_CONTENT, VR::CS, "SEPARATE"));
    with_children(o, children)
}

/// A TEXT item.
pub fn text_item(rel: Rel, concept: &Code, value: &str) -> InMemDicomObject {
    let mut o = item(rel, "TEXT", Some(concept));
    o.put(text(tags::TEXT_VALUE, VR::UT, value));
    o
}

/// A CODE item whose value is `value`.
pub fn code_item(rel: Rel, concept: &Code, value: &Code) -> InMemDicomObject {
    let mut o = item(rel, "CODE", Some(concept));
    o.put(value.sequence(tags::CONCEPT_CODE_SEQUENCE));
    o
}

/// A UIDREF item.
pub fn uid_item(rel: Rel, concept: &Code, uid: &str) -> InMemDicomObject {
    let mut o = item(rel, "UIDREF", Some(concept));
    o.put(text(tags::UID, VR::UI, uid));
    o
}

/// A decimal string of at most 16 characters (a DS value): `decimals` places,
/// fewer when the number is long.
pub fn decimal(value: f64, decimals: usize) -> String {
    (0..=decimals)
        .rev()
        .map(|d| format!("{value:.d$}"))
        .find(|s| s.len() <= 16)
        .unwrap_or_else(|| format!("{value:.3e}"))
}

/// A NUM item: `value` in `units`, with `children` (e.g. where it was measured).
pub fn num_item(
    rel: Rel,
    concept: &Code,
    value: &str,
    units: &Code,
    children: Vec<InMemDicomObject>,
) -> InMemDicomObject {
    let mut o = item(rel, "NUM", Some(concept));
    o.put(sequence(
        tags::MEASURED_VALUE_SEQUENCE,
        vec![object([
            units.sequence(tags::MEASUREMENT_UNITS_CODE_SEQUENCE),
            text(tags::NUMERIC_VALUE, VR::DS, value),
        ])],
    ));
    with_children(o, children)
}

/// An IMAGE item referencing an instance, and its 1-based frame when given.
pub fn image_item(
    rel: Rel,
    concept: Option<&Code>,
    sop_class_uid: &str,
    sop_instance_uid: &str,
    frame: Option<usize>,
) -> InMemDicomObject {
    let mut o = item(rel, "IMAGE", concept);
    let mut r = object([
        text(tags::REFERENCED_SOP_CLASS_UID, VR::UI, sop_class_uid),
        text(tags::REFERENCED_SOP_INSTANCE_UID, VR::UI, sop_instance_uid),
    ]);
    if let Some(n) = frame {
        r.put(text(tags::REFERENCED_FRAME_NUMBER, VR::IS, &n.to_string()));
    }
    o.put(sequence(tags::REFERENCED_SOP_SEQUENCE, vec![r]));
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimals_fit_a_ds() {
        assert_eq!(decimal(57.123456, 4), "57.1235");
        assert_eq!(decimal(-3.0, 2), "-3.00");
        assert!(decimal(1.0e20, 4).len() <= 16);
    }

    #[test]
    fn a_num_item_carries_its_value_and_units() {
        let c = Code::new("PSA", "99STENO", "x");
        let u = Code::new("%", "UCUM", "percent");
        let o = num_item(Rel::Contains, &c, "50.5", &u, vec![]);
        let mv = o.element(tags::MEASURED_VALUE_SEQUENCE).unwrap();
        let first = &mv.items().unwrap()[0];
        assert_eq!(first.element(tags::NUMERIC_VALUE).unwrap().to_str().unwrap(), "50.5");
        assert_eq!(o.element(tags::VALUE_TYPE).unwrap().to_str().unwrap(), "NUM");
    }
}
