//! The threat Voronoi diagram as a planar graph, clipped to the operating area.
//!
//! Each cell is the operating rectangle cut by the bisector half-planes of its site's Delaunay
//! neighbours (spade, exact predicates), so the diagram is bounded for any input: no threats
//! (one cell, the area), one threat, two, all collinear, duplicates. The cell polygons' edges are
//! the graph: Voronoi edges inside the area plus the pieces of the area's border, so a start
//! or target anywhere in the area lies in a bounded convex cell whose corners it can be joined
//! to in a straight line without leaving it.
//!
//! Shared vertices are computed once per adjacent cell; they are merged within a tolerance of
//! 1e-9 of the area diagonal, and edges that become zero-length are dropped.

use std::collections::HashMap;

use spade::handles::FixedVertexHandle;
use spade::{DelaunayTriangulation, Point2, Triangulation};

use crate::geom::{Rect, V2};

/// Why a diagram could not be built.
#[derive(Debug, Clone, thiserror::Error, PartialEq)]
pub enum VoronoiError {
    #[error("operating area is empty or not finite: {0:?}")]
    BadArea(Rect),
    #[error("threat {index} at ({n}, {e}) is not a finite position", n = .pos.x, e = .pos.y)]
    BadSite { index: usize, pos: V2 },
    #[error("triangulation failed: {0}")]
    Triangulation(String),
}

/// The clipped Voronoi diagram of the threat sites.
pub struct VoronoiGraph {
    area: Rect,
    vertices: Vec<V2>,
    edges: Vec<[u32; 2]>,
    /// Unique site positions (duplicates of a threat share one cell).
    sites: Vec<V2>,
    /// Per site, its cell polygon as vertex ids; with no sites, the one cell of the whole area.
    cells: Vec<Vec<u32>>,
    triangulation: DelaunayTriangulation<Point2<f64>>,
    merge_tol: f64,
}

impl std::fmt::Debug for VoronoiGraph {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VoronoiGraph")
            .field("area", &self.area)
            .field("vertices", &self.vertices.len())
            .field("edges", &self.edges.len())
            .field("sites", &self.sites.len())
            .finish()
    }
}

/// Coordinates below this magnitude are flushed to zero: spade rejects them (they are
/// meaningless in metres anyway).
const FLUSH: f64 = 1e-30;

fn flush(x: f64) -> f64 {
    if x.abs() < FLUSH { 0.0 } else { x }
}

impl VoronoiGraph {
    pub fn build(threats: &[V2], area: Rect) -> Result<Self, VoronoiError> {
        let size = area.size();
        if !(area.min.x.is_finite()
            && area.min.y.is_finite()
            && area.max.x.is_finite()
            && area.max.y.is_finite())
            || size.x <= 0.0
            || size.y <= 0.0
        {
            return Err(VoronoiError::BadArea(area));
        }
        for (index, &pos) in threats.iter().enumerate() {
            if !(pos.x.is_finite() && pos.y.is_finite()) {
                return Err(VoronoiError::BadSite { index, pos });
            }
        }
        // Unique sites in first-seen order (sorting only to find the duplicates).
        let mut order: Vec<usize> = (0..threats.len()).collect();
        let key = |p: V2| (flush(p.x).to_bits(), flush(p.y).to_bits());
        order.sort_by_key(|&i| (key(threats[i]), i));
        let mut keep = vec![false; threats.len()];
        for (j, &i) in order.iter().enumerate() {
            keep[i] = j == 0 || key(threats[order[j - 1]]) != key(threats[i]);
        }
        let sites: Vec<V2> = threats
            .iter()
            .zip(&keep)
            .filter(|(_, k)| **k)
            .map(|(p, _)| V2::new(flush(p.x), flush(p.y)))
            .collect();
        let points: Vec<Point2<f64>> = sites.iter().map(|p| Point2::new(p.x, p.y)).collect();
        let triangulation = DelaunayTriangulation::<Point2<f64>>::bulk_load_stable(points)
            .map_err(|e| VoronoiError::Triangulation(format!("{e:?}")))?;
        if triangulation.num_vertices() != sites.len() {
            return Err(VoronoiError::Triangulation(format!(
                "{} unique sites became {} vertices",
                sites.len(),
                triangulation.num_vertices()
            )));
        }

        let merge_tol = (1e-9 * area.diagonal()).max(1e-9);
        let mut merger = VertexMerger::new(area.min, merge_tol);
        let mut cells = Vec::with_capacity(sites.len().max(1));
        let box_poly = area.corners().to_vec();
        if sites.is_empty() {
            cells.push(box_poly.iter().map(|&p| merger.id(p)).collect());
        } else {
            let mut poly = Vec::with_capacity(16);
            let mut scratch = Vec::with_capacity(16);
            for (i, &site) in sites.iter().enumerate() {
                poly.clear();
                poly.extend_from_slice(&box_poly);
                let v = triangulation.vertex(FixedVertexHandle::from_index(i));
                for edge in v.out_edges() {
                    let other = sites[edge.to().fix().index()];
                    clip_halfplane(&poly, site, other, &mut scratch);
                    std::mem::swap(&mut poly, &mut scratch);
                    if poly.is_empty() {
                        break;
                    }
                }
                let mut ids: Vec<u32> = Vec::with_capacity(poly.len());
                for &p in &poly {
                    let id = merger.id(p);
                    if ids.last() != Some(&id) {
                        ids.push(id);
                    }
                }
                while ids.len() > 1 && ids.first() == ids.last() {
                    ids.pop();
                }
                if ids.len() < 3 {
                    ids.clear();
                }
                cells.push(ids);
            }
        }
        let mut edges: Vec<[u32; 2]> = Vec::new();
        for cell in &cells {
            for (k, &a) in cell.iter().enumerate() {
                let b = cell[(k + 1) % cell.len()];
                if a != b {
                    edges.push([a.min(b), a.max(b)]);
                }
            }
        }
        edges.sort_unstable();
        edges.dedup();
        Ok(VoronoiGraph {
            area,
            vertices: merger.vertices,
            edges,
            sites,
            cells,
            triangulation,
            merge_tol,
        })
    }

    pub fn area(&self) -> Rect {
        self.area
    }

    pub fn vertices(&self) -> &[V2] {
        &self.vertices
    }

    /// Undirected edges as `[lower id, higher id]`, sorted, no duplicates, no loops.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    pub fn sites(&self) -> &[V2] {
        &self.sites
    }

    /// The tolerance within which two points are the same vertex.
    pub fn merge_tol(&self) -> f64 {
        self.merge_tol
    }

    /// Index of the cell containing `p` (the nearest site's; the area's when there are no sites).
    pub fn cell_of(&self, p: V2) -> usize {
        if self.sites.is_empty() {
            return 0;
        }
        self.triangulation
            .nearest_neighbor(Point2::new(flush(p.x), flush(p.y)))
            .map(|v| v.fix().index())
            .unwrap_or(0)
    }

    /// Vertex ids of a cell's polygon, in order around it.
    pub fn cell(&self, index: usize) -> &[u32] {
        self.cells.get(index).map(Vec::as_slice).unwrap_or(&[])
    }

    /// The cells next to cell `index` (their sites are the Delaunay neighbours of its site).
    pub fn neighbours(&self, index: usize) -> Vec<usize> {
        if index >= self.sites.len() {
            return Vec::new();
        }
        self.triangulation
            .vertex(FixedVertexHandle::from_index(index))
            .out_edges()
            .map(|e| e.to().fix().index())
            .collect()
    }

    /// A vertex within the merge tolerance of `p`, if any.
    pub fn vertex_at(&self, p: V2) -> Option<u32> {
        let cell = self.cells.get(self.cell_of(p))?;
        cell.iter()
            .copied()
            .find(|&v| (self.vertices[v as usize] - p).norm() <= self.merge_tol)
    }
}

/// Keeps the part of convex polygon `poly` closer to `site` than to `other`.
fn clip_halfplane(poly: &[V2], site: V2, other: V2, out: &mut Vec<V2>) {
    out.clear();
    let n = other - site;
    let mid = (site + other) * 0.5;
    let m = poly.len();
    for i in 0..m {
        let p = poly[i];
        let q = poly[(i + 1) % m];
        let dp = (p - mid).dot(&n);
        let dq = (q - mid).dot(&n);
        if dp <= 0.0 {
            out.push(p);
        }
        if (dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0) {
            let t = dp / (dp - dq);
            out.push(p + (q - p) * t);
        }
    }
}

/// A multiply-shift hasher for integer bucket keys (SipHash is the slow part otherwise).
#[derive(Default)]
struct BucketHasher(u64);

impl std::hash::Hasher for BucketHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
    fn write_i64(&mut self, x: i64) {
        self.write_u64(x as u64);
    }
}

type Buckets = HashMap<(i64, i64), u32, std::hash::BuildHasherDefault<BucketHasher>>;

/// Assigns one id to all points within a tolerance: a hash grid of buckets 64 tolerances wide,
/// each a linked list of ids; neighbouring buckets are searched only for points near an edge.
struct VertexMerger {
    origin: V2,
    tol: f64,
    bucket: f64,
    heads: Buckets,
    next: Vec<u32>,
    vertices: Vec<V2>,
}

const END: u32 = u32::MAX;

impl VertexMerger {
    fn new(origin: V2, tol: f64) -> Self {
        VertexMerger {
            origin,
            tol,
            bucket: 64.0 * tol,
            heads: Buckets::default(),
            next: Vec::new(),
            vertices: Vec::new(),
        }
    }

    fn id(&mut self, p: V2) -> u32 {
        let r = (p - self.origin) / self.bucket;
        let (bx, by) = (r.x.floor(), r.y.floor());
        let key = (bx as i64, by as i64);
        // Which neighbours can hold a point within tol: only those whose edge is that close.
        let f = self.tol / self.bucket;
        let (fx, fy) = (r.x - bx, r.y - by);
        let xs: &[i64] = if fx < f {
            &[0, -1]
        } else if fx > 1.0 - f {
            &[0, 1]
        } else {
            &[0]
        };
        let ys: &[i64] = if fy < f {
            &[0, -1]
        } else if fy > 1.0 - f {
            &[0, 1]
        } else {
            &[0]
        };
        let mut best: Option<(f64, u32)> = None;
        for &dx in xs {
            for &dy in ys {
                let mut id = self
                    .heads
                    .get(&(key.0 + dx, key.1 + dy))
                    .copied()
                    .unwrap_or(END);
                while id != END {
                    let d = (self.vertices[id as usize] - p).norm();
                    if d <= self.tol && best.is_none_or(|(bd, bid)| (d, id) < (bd, bid)) {
                        best = Some((d, id));
                    }
                    id = self.next[id as usize];
                }
            }
        }
        if let Some((_, id)) = best {
            return id;
        }
        let id = self.vertices.len() as u32;
        self.vertices.push(p);
        let head = self.heads.entry(key).or_insert(END);
        self.next.push(*head);
        *head = id;
        id
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area() -> Rect {
        Rect {
            min: V2::new(0.0, 0.0),
            max: V2::new(100.0, 100.0),
        }
    }

    /// Every graph edge is equidistant from its two nearest sites (a Voronoi edge) or lies on
    /// the area's border, and every cell contains its site.
    fn check_invariants(g: &VoronoiGraph) {
        let a = g.area();
        let tol = 1e-7 * a.diagonal();
        for &[u, v] in g.edges() {
            assert_ne!(u, v);
            let (p, q) = (g.vertices()[u as usize], g.vertices()[v as usize]);
            assert!((p - q).norm() > g.merge_tol());
            let m = (p + q) * 0.5;
            let on_border = |x: V2| {
                (x.x - a.min.x).abs() < tol
                    || (x.x - a.max.x).abs() < tol
                    || (x.y - a.min.y).abs() < tol
                    || (x.y - a.max.y).abs() < tol
            };
            if g.sites().len() >= 2 {
                let mut d: Vec<f64> = g.sites().iter().map(|s| (s - m).norm()).collect();
                d.sort_by(f64::total_cmp);
                let border = on_border(p) && on_border(q) && on_border(m);
                assert!(
                    border || (d[1] - d[0]).abs() < 1e-6 * a.diagonal(),
                    "edge {p:?}-{q:?} is neither Voronoi nor border: {:?}",
                    &d[..2]
                );
            }
            assert!(a.grow(tol).contains(p) && a.grow(tol).contains(q));
        }
        for (i, &s) in g.sites().iter().enumerate() {
            if a.contains(s) {
                assert!(g.cell(i).len() >= 3, "site {i} has no cell");
                assert_eq!(g.cell_of(s), i);
            }
        }
    }

    #[test]
    fn no_threats_gives_the_area() {
        let g = VoronoiGraph::build(&[], area()).unwrap();
        assert_eq!(g.vertices().len(), 4);
        assert_eq!(g.edges().len(), 4);
        assert_eq!(g.cell(g.cell_of(V2::new(10.0, 10.0))).len(), 4);
    }

    #[test]
    fn one_and_two_threats() {
        let g = VoronoiGraph::build(&[V2::new(50.0, 50.0)], area()).unwrap();
        assert_eq!(g.edges().len(), 4);
        let g = VoronoiGraph::build(&[V2::new(50.0, 30.0), V2::new(50.0, 70.0)], area()).unwrap();
        // The bisector e = 50 splits the square: 6 vertices, 7 edges.
        assert_eq!(g.vertices().len(), 6);
        assert_eq!(g.edges().len(), 7);
        check_invariants(&g);
    }

    #[test]
    fn collinear_and_duplicate_threats() {
        let t: Vec<V2> = (0..6)
            .map(|i| V2::new(10.0 + 15.0 * i as f64, 40.0))
            .collect();
        let mut dup = t.clone();
        dup.push(t[2]);
        dup.push(t[4]);
        let g = VoronoiGraph::build(&dup, area()).unwrap();
        assert_eq!(g.sites().len(), 6);
        // Five parallel bisectors across the square: 4 corners + 10 crossings; 5 bisector edges,
        // 6 + 6 pieces of the long sides, the two short sides.
        assert_eq!(g.vertices().len(), 14);
        assert_eq!(g.edges().len(), 19);
        check_invariants(&g);
    }

    #[test]
    fn cocircular_threats_merge_the_degenerate_vertex() {
        // Four sites on a circle: one Voronoi vertex of degree four at the centre.
        let c = V2::new(50.0, 50.0);
        let t: Vec<V2> = (0..4)
            .map(|k| {
                let a = std::f64::consts::FRAC_PI_2 * k as f64 + 0.3;
                c + V2::new(a.cos(), a.sin()) * 20.0
            })
            .collect();
        let g = VoronoiGraph::build(&t, area()).unwrap();
        let centre = g
            .vertices()
            .iter()
            .filter(|v| (**v - c).norm() < 1e-6)
            .count();
        assert_eq!(centre, 1);
        let deg = g
            .edges()
            .iter()
            .filter(|e| {
                e.iter()
                    .any(|&v| (g.vertices()[v as usize] - c).norm() < 1e-6)
            })
            .count();
        assert_eq!(deg, 4);
        check_invariants(&g);
    }

    #[test]
    fn square_lattice_is_fully_degenerate_and_still_clean() {
        let mut t = Vec::new();
        for i in 0..5 {
            for j in 0..5 {
                t.push(V2::new(10.0 + 20.0 * i as f64, 10.0 + 20.0 * j as f64));
            }
        }
        let g = VoronoiGraph::build(&t, area()).unwrap();
        // Lines n = 20, 40, 60, 80 and e = same, plus the border: a 5x5 grid of squares.
        assert_eq!(g.vertices().len(), 36);
        assert_eq!(g.edges().len(), 60);
        check_invariants(&g);
    }

    #[test]
    fn sites_outside_the_area_still_cut_it() {
        let t = [
            V2::new(-50.0, 50.0),
            V2::new(150.0, 50.0),
            V2::new(50.0, 50.0),
        ];
        let g = VoronoiGraph::build(&t, area()).unwrap();
        check_invariants(&g);
        // The outside sites' cells reach the area only along its border: no area of their own.
        assert!(g.cell(0).is_empty() && g.cell(1).is_empty());
        assert_eq!(g.cell(2).len(), 4);
    }

    #[test]
    fn bad_input_is_an_error() {
        assert!(matches!(
            VoronoiGraph::build(&[V2::new(f64::NAN, 0.0)], area()),
            Err(VoronoiError::BadSite { index: 0, .. })
        ));
        let flat = Rect {
            min: V2::new(0.0, 0.0),
            max: V2::new(0.0, 10.0),
        };
        assert!(matches!(
            VoronoiGraph::build(&[], flat),
            Err(VoronoiError::BadArea(_))
        ));
    }
}
