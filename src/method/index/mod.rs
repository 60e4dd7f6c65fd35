//! The keys of the GiST index over `motion_features`, and the lower bound of `<~>` each gives.
//!
//! A leaf entry keeps its value's own trajectory, so its bound is the exact trajectory DTW `T`
//! the score would pay. An inner entry keeps a box around the trajectories below it, per
//! trajectory sample and coordinate (min and max), and its bound is the same DTW with each cell's
//! cost the least any value in the box could pay (`distance::trajectory::box_distance`,
//! which reads the box's rows as the key stores them).
//!
//! A leaf also keeps its value's codes and duration (a coded leaf). Its codes and trajectory give
//! every joint distance of the pair but for the speed term (`distance::joint::JointRanges`), so
//! the bound can follow the statement's tree: a row whose distances, whatever its speeds, lead
//! only to rejecting leaves is bounded by the least a rejected pair scores, and a scan never reads
//! it while better rows remain (a query far from every row, whose tenth answer scores 0.5 or
//! more, would otherwise read every row whose trajectory comes that close, only for the tree to
//! reject nearly all). Its duration answers `~@` at the leaf, without reading the row.
//!
//! A wide box, as the boxes high in the tree are, is kept at half the time resolution: one row of
//! minima and maxima for each pair of consecutive samples (sample `j` of every value below lies
//! in row `j / STRIDE`, so the bound still holds). That halves its size where merging the pairs
//! widens the box by little (`COARSE_SLACK`), so an upper page holds twice the entries: the tree
//! is shallower, an insert touches fewer pages and keys, and a scan descends through fewer boxes,
//! while the boxes near the leaves, which decide which rows a scan reads, stay sharp.
//!
//! Keys depend on no model, so a retrain never invalidates an index. Their bound holds under
//! every tree: every pair scores at least `f(T) = T / (1 + T)`, a pair the tree rejects a
//! penalty more (see `cascade`), so `f(LB_T)` is a lower bound of the score for every value below
//! an entry, where `LB_T <= T` is the key's trajectory bound; and a coded leaf's bound adds the
//! least penalty the tree of the model the statement's `<~>` compares with could give its row
//! (`cascade::least_penalty`).
//!
//! Layout (little-endian): u16 key version (3), u16 samples S, u16 coordinates W, u16 kind; a
//! leaf key (kind 0) then holds S x W trajectory bytes (i8), a box (kind 1) S x W minima and
//! S x W maxima, a box of sample pairs (kind 2) S/STRIDE x W minima and maxima, a coded leaf
//! (kind 3) the trajectory bytes, every coded joint's code samples (5 bits each, packed, 160
//! bytes) and the value's frames (u32) and frame rate (f32): 992 bytes, eight leaves to a page.
//! A packed leaf (kind 4) is a coded leaf whose trajectory is kept coordinate by coordinate:
//! each coordinate's least value (W bytes, i8), its width in bits (W nibbles: the fewest that
//! hold its range over the samples, 0 to 8), then for each coordinate its S offsets from that
//! least value in that many bits (S x width / 8 bytes, sample 0 in the lowest bits). Most joints
//! move a few quanta relative to the root over a clip, so a leaf of a library of clips is about
//! 500 bytes, fourteen to a page. A value is kept as a packed leaf where that is smaller, as a
//! coded leaf otherwise. A scan unpacks a packed leaf in one vector pass before its bound (about
//! half the bound's cost), so the bound is exactly a coded leaf's.
//! Leaves of kinds 0 and 3, which indexes built before hold, stay valid (kind 0 bounded by its
//! trajectory alone; `REINDEX` makes them packed). A key with S = 0 covers everything. Keys are
//! stored without Postgres' own compression (the key type's storage is `plain`): a general
//! decompressor at every visit would cost more than its bound saves.

mod bound;
mod keys;
mod order;
mod order_basis;
mod split;
#[cfg(test)]
mod tests;

pub use bound::PreparedQuery;
pub use keys::{growth_of, leaf_key, union_of, IndexKey, COARSE_SLACK, KEY_VERSION, STRIDE};
pub use order::{build_order, OrderCache};
pub use split::pick_split;
