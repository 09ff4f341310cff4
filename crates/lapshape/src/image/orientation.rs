//! Orientation codes such as RAS or PIR (filled by the image-core work).
