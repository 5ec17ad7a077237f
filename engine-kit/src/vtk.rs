//! VTK XML snapshots as ParaView itself writes them: binary, zlib-compressed, in one appended
//! block after the XML (VTK's "XML File Formats", `header_type="UInt64"`,
//! `compressor="vtkZLibDataCompressor"`, `encoding="raw"`). Against ASCII this is several times
//! smaller and exact to the bit (`docs/ARCHITECTURE.md`, outputs).
//!
//! Each array is cut into blocks of [`BLOCK_BYTES`] that are compressed one by one, behind a
//! header of `UInt64`s: the block count, the block size, the size of the last block when it is
//! partial (0 when it is full), and the compressed size of every block.

use flate2::write::ZlibEncoder;
use flate2::Compression;
use std::fmt::Write as _;
use std::io::Write;
use std::path::Path;

/// Uncompressed bytes per compressed block (VTK's own default).
pub const BLOCK_BYTES: usize = 32 * 1024;

/// A value type of a VTK data array.
pub trait VtkValue: Copy {
    /// The VTK type name (`Float64`, `UInt8`, ...).
    const TYPE: &'static str;
    fn put(self, out: &mut Vec<u8>);
}

macro_rules! vtk_value {
    ($($t:ty => $name:literal),*) => {$(
        impl VtkValue for $t {
            const TYPE: &'static str = $name;
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
        }
    )*};
}
vtk_value!(f64 => "Float64", u8 => "UInt8", u32 => "UInt32", u64 => "UInt64", i64 => "Int64");

/// The appended data of one file, built array by array.
#[derive(Default)]
pub struct Appended {
    bytes: Vec<u8>,
    raw: Vec<u8>,
}

impl Appended {
    /// Compresses one array (`components` values per tuple, tuple after tuple) into the
    /// appended block and returns its `<DataArray .../>` element, `Name` omitted when `name`
    /// is empty (the points of a PolyData).
    pub fn array<T: VtkValue>(
        &mut self,
        name: &str,
        components: usize,
        values: impl IntoIterator<Item = T>,
    ) -> std::io::Result<String> {
        self.raw.clear();
        for v in values {
            v.put(&mut self.raw);
        }
        let offset = self.bytes.len();
        let blocks: Vec<Vec<u8>> = self
            .raw
            .chunks(BLOCK_BYTES)
            .map(|block| {
                let mut z = ZlibEncoder::new(Vec::new(), Compression::fast());
                z.write_all(block)?;
                z.finish()
            })
            .collect::<std::io::Result<_>>()?;
        let header = [
            blocks.len() as u64,
            BLOCK_BYTES as u64,
            (self.raw.len() % BLOCK_BYTES) as u64,
        ];
        let sizes = blocks.iter().map(|b| b.len() as u64);
        for word in header.into_iter().chain(sizes) {
            self.bytes.extend_from_slice(&word.to_le_bytes());
        }
        for block in &blocks {
            self.bytes.extend_from_slice(block);
        }
        let mut element = format!(r#"<DataArray type="{}""#, T::TYPE);
        if !name.is_empty() {
            let _ = write!(element, r#" Name="{name}""#);
        }
        let _ = write!(
            element,
            r#" NumberOfComponents="{components}" format="appended" offset="{offset}"/>"#
        );
        Ok(element)
    }

    /// Writes the file: the XML `body` (the dataset element with the arrays' elements in it)
    /// of a `kind` dataset (`ImageData`, `PolyData`), then the appended block.
    pub fn write(&self, path: &Path, kind: &str, body: &str) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(w, r#"<?xml version="1.0"?>"#)?;
        writeln!(
            w,
            r#"<VTKFile type="{kind}" version="1.0" byte_order="LittleEndian" header_type="UInt64" compressor="vtkZLibDataCompressor">"#
        )?;
        writeln!(w, "{body}")?;
        write!(w, "<AppendedData encoding=\"raw\">\n_")?;
        w.write_all(&self.bytes)?;
        writeln!(w, "\n</AppendedData>\n</VTKFile>")?;
        w.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use flate2::read::ZlibDecoder;
    use std::io::Read;

    /// Reads one array back by the format's description alone: the header words, then the
    /// blocks, each inflated.
    fn read_back(bytes: &[u8], offset: usize) -> Vec<u8> {
        let word = |i: usize| {
            let at = offset + 8 * i;
            u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize
        };
        let (n, size, last) = (word(0), word(1), word(2));
        let mut at = offset + 8 * (3 + n);
        let mut out = Vec::new();
        for b in 0..n {
            let mut block = Vec::new();
            ZlibDecoder::new(&bytes[at..at + word(3 + b)])
                .read_to_end(&mut block)
                .unwrap();
            let expected = if b + 1 == n && last != 0 { last } else { size };
            assert_eq!(
                block.len(),
                expected,
                "block {b} inflates to its stated size"
            );
            out.extend(block);
            at += word(3 + b);
        }
        out
    }

    #[test]
    fn arrays_of_every_length_read_back_bit_for_bit() {
        // Empty, one partial block, exactly one block, several blocks with a partial end.
        for len in [0, 1, BLOCK_BYTES / 8, BLOCK_BYTES / 8 * 3 + 5] {
            let values: Vec<f64> = (0..len).map(|i| (i as f64).sqrt() * -1e-7).collect();
            let mut data = Appended::default();
            let first = data.array("ids", 1, (0..len as u64).rev()).unwrap();
            let second = data.array("x", 1, values.iter().copied()).unwrap();
            let offset = |e: &str| {
                e.split("offset=\"")
                    .nth(1)
                    .unwrap()
                    .split('"')
                    .next()
                    .unwrap()
                    .parse()
                    .unwrap()
            };
            assert_eq!(offset(&first), 0);
            let back = read_back(&data.bytes, offset(&second));
            let x: Vec<f64> = back
                .chunks(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
                .collect();
            assert_eq!(x, values, "length {len}");
            let ids = read_back(&data.bytes, 0);
            assert_eq!(ids.len(), 8 * len);
        }
    }

    #[test]
    fn a_point_array_has_no_name_and_an_element_names_its_type() {
        let mut data = Appended::default();
        let points = data.array("", 3, [0.0f64; 6]).unwrap();
        assert!(!points.contains("Name="), "{points}");
        let mask = data.array("solid_mask", 1, [1u8, 0]).unwrap();
        assert!(
            mask.starts_with(r#"<DataArray type="UInt8" Name="solid_mask""#),
            "{mask}"
        );
    }
}
