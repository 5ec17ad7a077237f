//! Agglomerates: connected components of the contact graph (particles that touch, or JKR pairs
//! still attached), by union-find.

/// Component label of each slot and the component sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct Agglomerates {
    /// Label of each slot (0..components), in order of first appearance.
    pub label: Vec<u32>,
    /// Size of each component.
    pub sizes: Vec<u32>,
}

impl Agglomerates {
    pub fn from_contacts(n: usize, contacts: &[(usize, usize)]) -> Self {
        let mut parent: Vec<usize> = (0..n).collect();
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for &(a, b) in contacts {
            let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
            if ra != rb {
                parent[ra.max(rb)] = ra.min(rb);
            }
        }
        let mut label = vec![u32::MAX; n];
        let mut root_label = vec![u32::MAX; n];
        let mut sizes = Vec::new();
        for i in 0..n {
            let r = find(&mut parent, i);
            if root_label[r] == u32::MAX {
                root_label[r] = sizes.len() as u32;
                sizes.push(0);
            }
            label[i] = root_label[r];
            sizes[label[i] as usize] += 1;
        }
        Self { label, sizes }
    }

    /// Agglomerates of two or more particles.
    pub fn count(&self) -> usize {
        self.sizes.iter().filter(|&&s| s >= 2).count()
    }

    /// Particles in the largest agglomerate (1 when none touch, 0 when empty).
    pub fn largest(&self) -> u32 {
        self.sizes.iter().copied().max().unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_of_a_small_graph() {
        // 0-1-2 chain, 3-4 pair, 5 alone.
        let a = Agglomerates::from_contacts(6, &[(0, 1), (2, 1), (3, 4)]);
        assert_eq!(a.count(), 2);
        assert_eq!(a.largest(), 3);
        assert_eq!(a.label[0], a.label[2]);
        assert_ne!(a.label[0], a.label[3]);
        assert_eq!(a.sizes.iter().sum::<u32>(), 6);
    }
}
