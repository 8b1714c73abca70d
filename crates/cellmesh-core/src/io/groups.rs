//! Named face groups (OBJ `o`/`g`/`usemtl`, ASCII STL `solid NAME`) turned into marker ids.
//!
//! # Conventions
//! Ids are decided after the whole file is read, so a name's id does not depend on where its
//! `# cellmesh-marker` comment stands:
//! 1. a name given an id by a `cellmesh-marker <id> <name>` comment gets that id;
//! 2. a name `marker_<int>` gets that integer (and no table entry: it is the writers' spelling
//!    of an id without a name);
//! 3. every other non-empty name gets the next free id 1, 2, 3 … in order of first use by a
//!    face, skipping ids that rules 1 and 2 hand out;
//! 4. faces outside any group, or in a group with an empty name, get 0.
//!
//! The table holds every commented entry and every name of rule 3.

use std::collections::{HashMap, HashSet};

use crate::mesh::MarkerTable;

/// Group names met while reading, with the faces' group handles to resolve at the end.
#[derive(Default)]
pub(crate) struct Groups {
    /// Handle (index + 1) of each interned name.
    handles: HashMap<Vec<u8>, u32>,
    names: Vec<Vec<u8>>,
    /// Handles in order of first use by a face.
    use_order: Vec<u32>,
    used: Vec<bool>,
    /// `cellmesh-marker` comments in file order.
    explicit: Vec<(i32, String)>,
}

impl Groups {
    /// The handle of a group name (words already joined by single spaces); 0 for the empty name.
    pub(crate) fn intern(&mut self, name: &[u8]) -> u32 {
        if name.is_empty() {
            return 0;
        }
        if let Some(&h) = self.handles.get(name) {
            return h;
        }
        self.names.push(name.to_vec());
        self.used.push(false);
        let h = self.names.len() as u32;
        self.handles.insert(name.to_vec(), h);
        h
    }

    /// Note that a face uses `handle` (call at least once per run of faces in one group).
    #[inline]
    pub(crate) fn mark_used(&mut self, handle: u32) {
        if handle == 0 {
            return;
        }
        let slot = &mut self.used[handle as usize - 1];
        if !*slot {
            *slot = true;
            self.use_order.push(handle);
        }
    }

    /// Record a `cellmesh-marker <id> <name>` comment.
    pub(crate) fn add_explicit(&mut self, id: i32, name: String) {
        self.explicit.push((id, name));
    }

    /// Marker ids for per-face handles, and the marker table.
    pub(crate) fn resolve(self, face_handles: &[u32]) -> (Vec<i32>, MarkerTable) {
        let mut table = MarkerTable::new();
        let mut explicit_by_name: HashMap<&[u8], i32> = HashMap::new();
        for (id, name) in &self.explicit {
            explicit_by_name.insert(name.as_bytes(), *id);
            table.insert(*id, name.clone(), None);
        }
        let mut id_of_handle = vec![0i32; self.names.len() + 1];
        let mut decided = vec![false; self.names.len() + 1];
        let mut reserved: HashSet<i32> = self.explicit.iter().map(|(id, _)| *id).collect();
        for &h in &self.use_order {
            let name = &self.names[h as usize - 1][..];
            let id = explicit_by_name
                .get(name)
                .copied()
                .or_else(|| marker_spelling(name));
            if let Some(id) = id {
                id_of_handle[h as usize] = id;
                decided[h as usize] = true;
                reserved.insert(id);
            }
        }
        let mut next = 1i32;
        for &h in &self.use_order {
            if decided[h as usize] {
                continue;
            }
            while reserved.contains(&next) {
                next = next.saturating_add(1);
            }
            let name = String::from_utf8_lossy(&self.names[h as usize - 1]).into_owned();
            table.insert(next, name, None);
            id_of_handle[h as usize] = next;
            reserved.insert(next);
        }
        let markers = face_handles
            .iter()
            .map(|&h| id_of_handle.get(h as usize).copied().unwrap_or(0))
            .collect();
        (markers, table)
    }
}

/// The id of a name spelled `marker_<int>`.
pub(crate) fn marker_spelling(name: &[u8]) -> Option<i32> {
    let digits = name.strip_prefix(b"marker_")?;
    if digits.first() == Some(&b'+') {
        return None;
    }
    i32::try_from(super::text::parse_i64(digits)?).ok()
}

/// The group name a writer uses for marker `id`: the table's name when it survives a round trip
/// through a group statement unchanged (non-empty, single spaces, no control characters, no `#`
/// that a reader could take for a comment), else `marker_<id>`.
pub(crate) fn group_name(table: &MarkerTable, id: i32) -> String {
    match table.name_of(id) {
        Some(name)
            if !name.is_empty()
                && !name.contains('#')
                && !name.chars().any(|c| c.is_control())
                && super::text::normalize_words(name.as_bytes()) == name.as_bytes() =>
        {
            name.to_string()
        }
        _ => format!("marker_{id}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_follow_rules() {
        let mut g = Groups::default();
        let a = g.intern(b"A");
        let m7 = g.intern(b"marker_7");
        let b = g.intern(b"B");
        let c = g.intern(b"C");
        g.add_explicit(1, "C".into());
        for h in [a, m7, b, c] {
            g.mark_used(h);
        }
        let (markers, table) = g.resolve(&[0, a, m7, b, c]);
        assert_eq!(markers, vec![0, 2, 7, 3, 1]);
        assert_eq!(table.name_of(2), Some("A"));
        assert_eq!(table.name_of(7), None);
        assert_eq!(table.len(), 3);
    }
}
