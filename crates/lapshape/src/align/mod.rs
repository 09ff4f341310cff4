//! Placement of the template on the target by centre of mass and principal axes (II.A).
