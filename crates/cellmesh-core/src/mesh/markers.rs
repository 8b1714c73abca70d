//! The marker table: integer ids on faces (or tets) and their names.

use std::collections::BTreeMap;

/// One named marker: a boundary (on faces) or a region (on tets).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Human name, e.g. `PSD`. Unique within a table.
    pub name: String,
    /// Optional RGBA colour in 0..=1, used by renderers and the Blender add-on.
    pub color: Option<[f32; 4]>,
}

/// Name ↔ id table of markers. Ids are the integers stored per face; 0 means "unmarked".
///
/// Ids without a name are allowed on faces; the table only records the ones that have one.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MarkerTable {
    entries: BTreeMap<i32, Marker>,
}

impl MarkerTable {
    /// An empty table.
    pub fn new() -> Self {
        Self::default()
    }

    /// Set the name (and colour) of `id`, replacing what was there. If another id had the same
    /// name, that entry loses it, so names stay unique.
    pub fn insert(&mut self, id: i32, name: impl Into<String>, color: Option<[f32; 4]>) {
        let name = name.into();
        self.entries.retain(|other, m| *other == id || m.name != name);
        self.entries.insert(id, Marker { name, color });
    }

    /// The entry of `id`.
    pub fn get(&self, id: i32) -> Option<&Marker> {
        self.entries.get(&id)
    }

    /// The name of `id`.
    pub fn name_of(&self, id: i32) -> Option<&str> {
        self.entries.get(&id).map(|m| m.name.as_str())
    }

    /// The id called `name`.
    pub fn id_of(&self, name: &str) -> Option<i32> {
        self.entries
            .iter()
            .find(|(_, m)| m.name == name)
            .map(|(id, _)| *id)
    }

    /// Remove `id` from the table.
    pub fn remove(&mut self, id: i32) -> Option<Marker> {
        self.entries.remove(&id)
    }

    /// Entries in ascending id order.
    pub fn iter(&self) -> impl Iterator<Item = (i32, &Marker)> {
        self.entries.iter().map(|(id, m)| (*id, m))
    }

    /// Number of named ids.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when no id has a name.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_stay_unique() {
        let mut t = MarkerTable::new();
        t.insert(11, "PSD", None);
        t.insert(12, "PSD", None);
        assert_eq!(t.id_of("PSD"), Some(12));
        assert_eq!(t.name_of(11), None);
        assert_eq!(t.len(), 1);
    }
}
