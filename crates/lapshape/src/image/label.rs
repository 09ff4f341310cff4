//! Label selection and label statistics (filled by the image-core work).
