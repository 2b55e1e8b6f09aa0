//! An objective from its spec.

use crate::load::SpecError;
use crate::resolve::Resolver;
use crate::spec::*;
use qpstack_core::jacobian::JacobianKind;
use qpstack_core::Objective;
use qpstack_tasks as lib;

pub(super) fn objective(
    res: &Resolver,
    o: &ObjectiveSpec,
    columns: &[usize],
) -> Result<Box<dyn Objective>, SpecError> {
    let loaded = res.loaded;
    match o {
        ObjectiveSpec::Regularisation { weight, variables } => {
            let cols = match variables {
                Some(v) => {
                    let cols = res.columns(v)?;
                    if let Some(c) = cols.iter().find(|c| !columns.contains(c)) {
                        let name = res.world.column_name(*c);
                        // Located at this objective: count the ones written before it.
                        let nth = loaded
                            .spec
                            .stages
                            .iter()
                            .flat_map(|s| &s.objectives)
                            .filter(|x| matches!(x, ObjectiveSpec::Regularisation { .. }))
                            .position(|x| std::ptr::eq(x, o))
                            .unwrap_or(0);
                        return Err(loaded.error_at(
                            "Regularisation",
                            nth,
                            format!("`{name}` is not a variable of this stage: an objective weighs only the stage's variables"),
                            Some("name groups or chains of the stage's `variables`".into()),
                        ));
                    }
                    cols
                }
                None => columns.to_vec(),
            };
            let r = lib::Regularisation::new("regularisation", cols, *weight)
                .map_err(|e| loaded.error("Regularisation", e.to_string(), None))?;
            Ok(Box::new(r))
        }
        ObjectiveSpec::Manipulability {
            of,
            weight,
            translational,
        } => {
            let (name, measured) = match of {
                ManipulabilitySpec::Arm { gripper, group } => {
                    let g = res.grasp("Manipulability")?;
                    let (tip, joints) = (res.link(gripper)?, res.group(group)?);
                    let tree = res.world.state.tree();
                    let moving = tree.moving(tip);
                    if let Some(&v) = joints.variables().iter().find(|v| !moving.contains(v)) {
                        return Err(loaded.error(
                            &format!("\"{group}\""),
                            format!(
                                "joint `{}` of group `{group}` does not move `{gripper}`: (9) is of the joints between the gripper and the grasp's reference",
                                tree.variable_names()[v]
                            ),
                            Some("name the group of that gripper's arm".into()),
                        ));
                    }
                    let measured = lib::Measured::Arm {
                        tip,
                        reference: g.reference,
                        group: joints,
                    };
                    (format!("manipulability {gripper}"), measured)
                }
                ManipulabilitySpec::VirtualChain(c) => (
                    format!("manipulability {c}"),
                    lib::Measured::VirtualChain {
                        chain: res.chain(c)?,
                    },
                ),
            };
            let rows = if *translational { 0..3 } else { 0..6 };
            let m = lib::ManipulabilityObjective::new(
                &name,
                measured,
                JacobianKind::Spatial,
                rows,
                *weight,
            )
            .map_err(|e| loaded.error("Manipulability", e.to_string(), None))?;
            Ok(Box::new(m))
        }
    }
}
