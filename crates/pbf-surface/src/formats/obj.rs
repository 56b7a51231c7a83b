//! Wavefront OBJ (text): `v`, `vn`, and `f a//a b//b c//c` (1-based, the normal's index the
//! vertex's).

use std::io::{self, Write};

use super::one_line;
use crate::mesh::Mesh;

pub(super) fn write_mesh(out: &mut impl Write, mesh: &Mesh, comment: &str) -> io::Result<()> {
    // Text through a buffer: one `write!` per number straight into a file would be a system
    // call each.
    let mut w = io::BufWriter::with_capacity(1 << 20, out);
    writeln!(w, "# {}", one_line(comment))?;
    for [x, y, z] in &mesh.vertices {
        writeln!(w, "v {x} {y} {z}")?;
    }
    for [x, y, z] in &mesh.normals {
        writeln!(w, "vn {x} {y} {z}")?;
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| u64::from(i) + 1);
        writeln!(w, "f {a}//{a} {b}//{b} {c}//{c}")?;
    }
    w.flush()
}
