//! vtk (being written).
