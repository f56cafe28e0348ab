//! A generator for a scene like the paper's Figure 4: a desk with a detailed monitor and
//! keyboard, a thermos and a teacup, 30,000+ triangles.
//!
//! SKELETON: the collision work fills this in.
