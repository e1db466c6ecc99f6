//! How surfaces scatter light under the path integrator: the materials' BSDFs ([`bsdf`]), the
//! GGX microfacets their rough lobes are made of ([`microfacet`]), and Fresnel's reflectance
//! with the mirror and refraction directions ([`fresnel`]). Each has its WGSL twin of the same
//! name in metaray-gpu's shaders, compared one by one in its `bsdf_twins` test.

pub mod bsdf;
pub mod fresnel;
pub mod microfacet;
