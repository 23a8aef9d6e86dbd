//! The cable-routing configuration struct [CDSM Sect. 2.3] as a robot
//! description: links with their parameters, cables as ordered attachment
//! points each on a link, per value a `nominal` and optionally a
//! `calibrated` (reference) entry. Validated like every robot file: errors
//! name file, line, column and field.

use nalgebra::Vector3;

use super::{Cdsm, LinkParams, Params};
use crate::error::ParamsError;
use crate::yaml::{Document, Node};

fn link_params(node: &Node) -> Result<LinkParams, ParamsError> {
    let m = node.map_of(&["lengths", "angles"])?;
    let lengths_node = m.req("lengths")?;
    let lengths = lengths_node.f64_array::<3>()?;
    if lengths.iter().any(|&l| l < 0.0) {
        return Err(lengths_node.error("sub-lengths must not be negative"));
    }
    let angles = m.req("angles")?.f64_array::<2>()?;
    m.finish()?;
    Ok(LinkParams { lengths, angles })
}

pub fn parse_cdsm(text: &str, origin: &str) -> Result<Cdsm, ParamsError> {
    let doc = Document::parse(text, origin)?;
    let root = doc
        .root()
        .map_of(&["name", "transmission", "links", "cables"])?;
    let name = root.req("name")?.str()?.to_string();
    let h_nominal = root.req("transmission")?.positive_f64()?;
    let mut nominal_links = Vec::new();
    let mut reference_links = Vec::new();
    let links_node = root.req("links")?;
    for (k, item) in links_node.seq()?.iter().enumerate() {
        let m = item.map_of(&["id", "nominal", "calibrated"])?;
        let id_node = m.req("id")?;
        if id_node.u32()? as usize != k + 1 {
            return Err(id_node.error(format!(
                "links are numbered 1, 2, ... in order: expected {}",
                k + 1
            )));
        }
        nominal_links.push(link_params(&m.req("nominal")?)?);
        reference_links.push(m.opt("calibrated").map(|n| link_params(&n)).transpose()?);
        m.finish()?;
    }
    if nominal_links.is_empty() {
        return Err(links_node.error("a serial manipulator needs at least one link"));
    }
    let p = nominal_links.len();
    let mut ids = Vec::new();
    let mut point_links = Vec::new();
    let (mut h, mut l0, mut points) = (Vec::new(), Vec::new(), Vec::new());
    let (mut h_ref, mut l0_ref, mut points_ref) = (Vec::new(), Vec::new(), Vec::new());
    let mut complete_reference = reference_links.iter().all(Option::is_some);
    for item in root.req("cables")?.seq()? {
        let m = item.map_of(&["id", "initial_length", "transmission_calibrated", "points"])?;
        let id_node = m.req("id")?;
        let id = id_node.u32()?;
        if ids.contains(&id) {
            return Err(id_node.error(format!("duplicate cable id {id}")));
        }
        ids.push(id);
        let il = m
            .req("initial_length")?
            .map_of(&["nominal", "calibrated"])?;
        l0.push(il.req("nominal")?.positive_f64()?);
        let l0c = il.opt("calibrated").map(|n| n.positive_f64()).transpose()?;
        il.finish()?;
        let hc = m
            .opt("transmission_calibrated")
            .map(|n| n.positive_f64())
            .transpose()?;
        h.push(h_nominal);
        let pts_node = m.req("points")?;
        let pts = pts_node.seq()?;
        if pts.len() < 2 {
            return Err(pts_node.error("a cable needs at least two attachment points"));
        }
        let (mut links, mut nominal, mut reference) = (Vec::new(), Vec::new(), Vec::new());
        for pt in &pts {
            let pm = pt.map_of(&["link", "nominal", "calibrated"])?;
            let link_node = pm.req("link")?;
            let link = link_node.u32()? as usize;
            if link > p {
                return Err(link_node.error(format!("link {link} does not exist (links 0..{p})")));
            }
            if let Some(&prev) = links.last()
                && link < prev
            {
                return Err(link_node.error(format!(
                    "link {link} after link {prev}: points run from the base outward"
                )));
            }
            links.push(link);
            nominal.push(pm.req("nominal")?.vector3()?);
            reference.push(pm.opt("calibrated").map(|n| n.vector3()).transpose()?);
            pm.finish()?;
        }
        m.finish()?;
        complete_reference &=
            l0c.is_some() && hc.is_some() && reference.iter().all(Option::is_some);
        h_ref.push(hc.unwrap_or(h_nominal));
        l0_ref.push(l0c.unwrap_or(0.0));
        points_ref.push(
            reference
                .iter()
                .map(|r| r.unwrap_or_else(Vector3::zeros))
                .collect::<Vec<_>>(),
        );
        point_links.push(links);
        points.push(nominal);
    }
    root.finish()?;
    let nominal = Params {
        h,
        l0,
        points,
        links: nominal_links,
        joint_offsets: vec![0.0; p],
    };
    let reference = complete_reference.then(|| Params {
        h: h_ref,
        l0: l0_ref,
        points: points_ref,
        links: reference_links
            .into_iter()
            .map(|l| l.expect("checked complete"))
            .collect(),
        joint_offsets: vec![0.0; p],
    });
    Ok(Cdsm {
        name,
        cable_ids: ids,
        point_links,
        nominal,
        reference,
    })
}
