//! VTK XML PolyData frames (`frames/particles_NNNNN.vtp`, raw appended binary) and the
//! ParaView collection `particles.pvd` that lists them with their simulated times.

use crate::particles::Particles;

struct Appended {
    xml: String,
    data: Vec<u8>,
}

impl Appended {
    fn array(&mut self, ty: &str, name: &str, comps: usize, bytes: Vec<u8>) {
        self.xml.push_str(&format!(
            "        <DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{comps}\" \
             format=\"appended\" offset=\"{}\"/>\n",
            self.data.len()
        ));
        self.data
            .extend_from_slice(&(bytes.len() as u64).to_le_bytes());
        self.data.extend_from_slice(&bytes);
    }
}

fn f32s(v: impl Iterator<Item = f64>) -> Vec<u8> {
    v.flat_map(|x| (x as f32).to_le_bytes()).collect()
}

/// Encode a frame as a `.vtp` file.
pub fn encode_vtp(p: &Particles, time: f64) -> Vec<u8> {
    let n = p.len();
    let mut a = Appended {
        xml: String::new(),
        data: Vec::new(),
    };
    let mut xml = String::new();
    xml.push_str("<?xml version=\"1.0\"?>\n");
    xml.push_str(
        "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n",
    );
    xml.push_str("  <PolyData>\n");
    xml.push_str("    <FieldData>\n");
    xml.push_str(&format!(
        "      <DataArray type=\"Float64\" Name=\"TimeValue\" NumberOfTuples=\"1\" format=\"ascii\">{time:e}</DataArray>\n"
    ));
    xml.push_str("    </FieldData>\n");
    xml.push_str(&format!(
        "    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">\n"
    ));
    a.xml
        .push_str("      <PointData Scalars=\"temperature\" Vectors=\"velocity\">\n");
    a.array(
        "Float32",
        "velocity",
        3,
        f32s(p.velocity.iter().flat_map(|v| [v.x, v.y, v.z])),
    );
    a.array(
        "Float32",
        "temperature",
        1,
        f32s(p.temperature.iter().copied()),
    );
    a.array("Float32", "beta", 1, f32s(p.beta.iter().copied()));
    a.array(
        "UInt8",
        "phase",
        1,
        p.phase.iter().map(|&x| x as u8).collect(),
    );
    a.array(
        "Int32",
        "body",
        1,
        p.body.iter().flat_map(|b| b.to_le_bytes()).collect(),
    );
    a.array("Float32", "density", 1, f32s(p.density.iter().copied()));
    a.array("Float32", "mass", 1, f32s(p.mass.iter().copied()));
    a.xml.push_str("      </PointData>\n");
    a.xml.push_str("      <Points>\n");
    a.array(
        "Float32",
        "Points",
        3,
        f32s(p.position.iter().flat_map(|v| [v.x, v.y, v.z])),
    );
    a.xml.push_str("      </Points>\n");
    a.xml.push_str("      <Verts>\n");
    a.array(
        "Int64",
        "connectivity",
        1,
        (0..n as i64).flat_map(|i| i.to_le_bytes()).collect(),
    );
    a.array(
        "Int64",
        "offsets",
        1,
        (1..=n as i64).flat_map(|i| i.to_le_bytes()).collect(),
    );
    a.xml.push_str("      </Verts>\n");
    xml.push_str(&a.xml);
    xml.push_str("    </Piece>\n  </PolyData>\n  <AppendedData encoding=\"raw\">\n   _");
    let mut out = xml.into_bytes();
    out.extend_from_slice(&a.data);
    out.extend_from_slice(b"\n  </AppendedData>\n</VTKFile>\n");
    out
}

/// The `.pvd` collection of `(time, relative file)` entries.
pub fn encode_pvd(entries: &[(f64, String)]) -> Vec<u8> {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (t, f) in entries {
        s.push_str(&format!(
            "    <DataSet timestep=\"{t:e}\" group=\"\" part=\"0\" file=\"{f}\"/>\n"
        ));
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    s.into_bytes()
}
