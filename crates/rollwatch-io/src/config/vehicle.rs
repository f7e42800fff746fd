//! The vehicle's tables (`[tractor]`, `[tyres]`, `[suspension]`, `[[implement]]`) and
//! the physics they must hold to: four wheels on the ground, tyres and springs that carry
//! the load.

use rollwatch_core::vehicle::{
    Heave, HitchSide, Implement, ImplementState, Lift, MassProperties, Payload, Suspension,
    Tractor, Tyres, VehicleConfig,
};

use super::MAX_IMPLEMENT_NAME_BYTES;
use super::check::Check;
use super::error::{ConfigError, Locator};
use super::raw::*;

/// A CG's x, y and height, each checked against its range (`height_words`: what the
/// height is measured from): an implement's and its payload's alike.
fn checked_cg(c: &Check, [x, y, h]: [&toml::Spanned<f64>; 3], height_words: &str) -> [f64; 3] {
    [
        c.num_range(
            "cg_x_from_rear_axle_m",
            x,
            -20.0,
            true,
            20.0,
            "metres ahead of the rear axle; negative behind it",
        ),
        c.num_range("cg_y_m", y, -10.0, true, 10.0, "metres, left positive"),
        c.num_positive("cg_height_m", h, 10.0, height_words),
    ]
}

/// Why the tyres cannot hold the tractor (model B/C), if they cannot.
pub(super) fn tyres_hold(
    tractor: &Tractor,
    tyres: &Tyres,
    implement: Option<&Implement>,
    state: ImplementState,
) -> Result<(), String> {
    let mass = MassProperties::combine_at(tractor, implement, state);
    let chassis = rollwatch_core::model::Chassis::new(tractor, &mass);
    rollwatch_core::model::compliant::CompliantModel::new(
        chassis,
        rollwatch_core::model::TyreStiffness::from(tyres),
    )
    .level_ground_check()
}

/// Why the suspension cannot hold the tractor (model C), if it cannot: the static front
/// load must lift the gas above its precharge, and with the tyres (if given) the tractor
/// must stand on four loaded wheels on a gentle slope.
pub(super) fn suspension_holds(
    tractor: &Tractor,
    tyres: Option<&Tyres>,
    suspension: &Suspension,
    implement: Option<&Implement>,
    state: ImplementState,
) -> Result<(), String> {
    let mass = MassProperties::combine_at(tractor, implement, state);
    let front_n =
        mass.mass_kg * rollwatch_core::vehicle::GRAVITY_MPS2 * mass.cg_x_m / tractor.wheelbase_m;
    rollwatch_core::model::suspension::holds(suspension, front_n)?;
    if let Some(t) = tyres {
        rollwatch_core::model::suspended::SuspendedModel::for_vehicle(
            tractor, t, suspension, &mass,
        )
        .level_ground_check()?;
    }
    Ok(())
}

/// The physical checks of a whole vehicle that no single key can make: it stands on
/// level ground with and without each implement, and its tyres (if given) hold it.
/// `parse` applies them with located errors; tools that build a [`VehicleConfig`] in
/// code (tests, generators) call this.
pub fn check_vehicle(cfg: &VehicleConfig) -> Result<(), String> {
    for imp in std::iter::once(None).chain(cfg.implements.iter().map(Some)) {
        for state in extreme_states(imp) {
            let at = |why: String| format!("{why}{}", state_words(imp, state));
            check_support(&cfg.tractor, imp, state).map_err(at)?;
            if let Some(t) = &cfg.tyres {
                tyres_hold(&cfg.tractor, t, imp, state).map_err(at)?;
            }
            if let Some(s) = &cfg.suspension {
                suspension_holds(&cfg.tractor, cfg.tyres.as_ref(), s, imp, state).map_err(at)?;
            }
        }
    }
    Ok(())
}

/// The states a physical check must hold in: the corners of the state box (hitch
/// lowered / raised × payload empty / full; the CG of any state lies in their convex
/// hull), or the configured state of a rigid implement.
pub(super) fn extreme_states(implement: Option<&Implement>) -> Vec<ImplementState> {
    let Some(imp) = implement.filter(|i| i.is_stateful()) else {
        return vec![ImplementState::LOWERED_EMPTY];
    };
    let hitch: &[f64] = if imp.lift.is_some() {
        &[0.0, 100.0]
    } else {
        &[0.0]
    };
    let fill: &[f64] = if imp.payload.is_some() {
        &[0.0, 100.0]
    } else {
        &[0.0]
    };
    hitch
        .iter()
        .flat_map(|&h| {
            fill.iter().map(move |&f| ImplementState {
                hitch_pct: h,
                fill_pct: f,
            })
        })
        .collect()
}

/// " (hitch raised, payload full)": which state a check failed in; empty for a rigid
/// implement.
pub(super) fn state_words(implement: Option<&Implement>, s: ImplementState) -> String {
    let Some(imp) = implement.filter(|i| i.is_stateful()) else {
        return String::new();
    };
    let mut parts = Vec::new();
    if imp.lift.is_some() {
        parts.push(if s.hitch_pct > 0.0 {
            "hitch raised"
        } else {
            "hitch lowered"
        });
    }
    if imp.payload.is_some() {
        parts.push(if s.fill_pct > 0.0 {
            "payload full"
        } else {
            "payload empty"
        });
    }
    format!(" ({})", parts.join(", "))
}

/// Why a CG is not supported on level ground, if it is not.
pub(super) fn check_support(
    tractor: &Tractor,
    implement: Option<&Implement>,
    state: ImplementState,
) -> Result<(), String> {
    let mass = MassProperties::combine_at(tractor, implement, state);
    if mass.cg_x_m <= 0.0 || mass.cg_x_m >= tractor.wheelbase_m {
        return Err(format!(
            "the centre of gravity is {:.3} m ahead of the rear axle, outside the wheelbase (0, {}) m: the tractor would tip over on level ground",
            mass.cg_x_m, tractor.wheelbase_m
        ));
    }
    let loads = mass.level_ground_loads_n(tractor);
    if loads.iter().any(|&f| f <= 0.0) {
        return Err(format!(
            "the centre of gravity is {:.3} m to the side, outside the rear track (±{} m): the tractor would tip over on level ground",
            mass.cg_y_m, tractor.rear_half_track_m
        ));
    }
    Ok(())
}

impl RawTractor {
    pub(super) fn validate(&self, locate: &Locator<'_>) -> Result<Tractor, ConfigError> {
        let c = Check::new(locate, "tractor");
        let wheelbase_m = c.num_positive(
            "wheelbase_m",
            &self.wheelbase_m,
            10.0,
            "metres, rear to front axle",
        );
        let front_half_track_m = c.num_positive(
            "front_half_track_m",
            &self.front_half_track_m,
            3.0,
            "metres, HALF the front track",
        );
        let rear_half_track_m = c.num_positive(
            "rear_half_track_m",
            &self.rear_half_track_m,
            3.0,
            "metres, HALF the rear track",
        );
        let pivot_height_m = c.num_positive(
            "pivot_height_m",
            &self.pivot_height_m,
            3.0,
            "metres above ground",
        );
        let t = Tractor {
            mass_kg: c.num_positive("mass_kg", &self.mass_kg, 100_000.0, "kilograms"),
            wheelbase_m,
            front_half_track_m,
            rear_half_track_m,
            cg_x_from_rear_axle_m: c.num_range(
                "cg_x_from_rear_axle_m",
                &self.cg_x_from_rear_axle_m,
                0.0,
                false,
                wheelbase_m,
                "metres ahead of the rear axle, inside the wheelbase",
            ),
            cg_y_m: c.num_range(
                "cg_y_m",
                &self.cg_y_m,
                -rear_half_track_m,
                false,
                rear_half_track_m,
                "metres, left positive, inside the rear track",
            ),
            cg_height_m: c.num_positive(
                "cg_height_m",
                &self.cg_height_m,
                5.0,
                "metres above ground",
            ),
            pivot_height_m,
            pivot_stop_deg: c.num_range(
                "pivot_stop_deg",
                &self.pivot_stop_deg,
                0.0,
                true,
                30.0,
                "degrees",
            ),
            rear_roll_centre_height_m: c.num_range(
                "rear_roll_centre_height_m",
                &self.rear_roll_centre_height_m,
                0.0,
                true,
                pivot_height_m,
                "metres above ground, at most the pivot height",
            ),
            front_tyre_width_m: c.num_range(
                "front_tyre_width_m",
                &self.front_tyre_width_m,
                0.0,
                false,
                2.0 * front_half_track_m,
                "metres; the tyres may not cross the centre line",
            ),
            rear_tyre_width_m: c.num_range(
                "rear_tyre_width_m",
                &self.rear_tyre_width_m,
                0.0,
                false,
                2.0 * rear_half_track_m,
                "metres; the tyres may not cross the centre line",
            ),
        };
        if t.cg_x_from_rear_axle_m >= t.wheelbase_m {
            c.note(c.fail(
                "cg_x_from_rear_axle_m",
                &self.cg_x_from_rear_axle_m,
                format!(
                    "must be < wheelbase_m = {} (inside the wheelbase)",
                    t.wheelbase_m
                ),
            ));
        }
        if t.cg_y_m.abs() >= t.rear_half_track_m {
            c.note(c.fail(
                "cg_y_m",
                &self.cg_y_m,
                format!(
                    "must be inside the rear track (|cg_y_m| < {})",
                    t.rear_half_track_m
                ),
            ));
        }
        c.done()?;
        Ok(t)
    }
}

impl RawTyres {
    pub(super) fn validate(&self, locate: &Locator<'_>) -> Result<Tyres, ConfigError> {
        let c = Check::new(locate, "tyres");
        const MAX: f64 = 1.0e8;
        let t = Tyres {
            front_vertical_n_per_m: c.num_positive(
                "front_vertical_n_per_m",
                &self.front_vertical_n_per_m,
                MAX,
                "N/m per tyre",
            ),
            front_lateral_n_per_m: c.num_positive(
                "front_lateral_n_per_m",
                &self.front_lateral_n_per_m,
                MAX,
                "N/m per tyre",
            ),
            rear_vertical_n_per_m: c.num_positive(
                "rear_vertical_n_per_m",
                &self.rear_vertical_n_per_m,
                MAX,
                "N/m per tyre",
            ),
            rear_lateral_n_per_m: c.num_positive(
                "rear_lateral_n_per_m",
                &self.rear_lateral_n_per_m,
                MAX,
                "N/m per tyre",
            ),
        };
        c.done()?;
        Ok(t)
    }
}

impl RawSuspension {
    pub(super) fn validate(
        &self,
        tractor: &Tractor,
        locate: &Locator<'_>,
    ) -> Result<Suspension, ConfigError> {
        let c = Check::new(locate, "suspension");
        if let Some(t) = &self.front_half_track_m
            && *t.get_ref() != tractor.front_half_track_m
        {
            c.note(c.fail(
                "front_half_track_m",
                t,
                format!(
                    "must equal [tractor] front_half_track_m = {} (the suspended wheels are the front wheels); or leave it out",
                    tractor.front_half_track_m
                ),
            ));
        }
        let piston_area_m2 = c.num_positive(
            "piston_area_m2",
            &self.piston_area_m2,
            0.1,
            "square metres, the bore of one actuator",
        );
        let rod_area_m2 = c.num_positive(
            "rod_area_m2",
            &self.rod_area_m2,
            0.1,
            "square metres, the rod of one actuator",
        );
        if rod_area_m2 >= piston_area_m2 {
            c.note(c.fail(
                "rod_area_m2",
                &self.rod_area_m2,
                format!(
                    "must be < piston_area_m2 = {piston_area_m2} (the annulus A_p − A_r would vanish)"
                ),
            ));
        }
        let heave = match &self.heave {
            None => Heave::default(),
            Some(h) => match h.get_ref().as_str() {
                "free" => Heave::Free,
                "blocked" => Heave::Blocked,
                other => {
                    c.note(locate.at(
                        h.span(),
                        "suspension.heave",
                        format!("\"{other}\": must be \"free\" or \"blocked\""),
                    ));
                    Heave::default()
                }
            },
        };
        let s = Suspension {
            heave,
            roll_stop_deg: match &self.roll_stop_deg {
                None => 8.0,
                Some(v) => c.num_positive(
                    "roll_stop_deg",
                    v,
                    30.0,
                    "degrees of body roll relative to the front wheels at the end of stroke",
                ),
            },
            roll_centre_height_m: c.num_positive(
                "roll_centre_height_m",
                &self.roll_centre_height_m,
                tractor.cg_height_m,
                "metres above ground, below the centre of gravity",
            ),
            tank_volume_m3: c.num_positive(
                "tank_volume_m3",
                &self.tank_volume_m3,
                0.1,
                "cubic metres of gas at the precharge, per tank",
            ),
            tank_precharge_pa: c.num_positive(
                "tank_precharge_pa",
                &self.tank_precharge_pa,
                1.0e8,
                "pascals, absolute",
            ),
            piston_area_m2,
            rod_area_m2,
            gas_exponent: c.num_range(
                "gas_exponent",
                &self.gas_exponent,
                1.0,
                true,
                1.67,
                "isentropic exponent: 1.4 for nitrogen, 1.0 isothermal",
            ),
            actuator_lever_arm_m: match &self.actuator_lever_arm_m {
                None => tractor.front_half_track_m,
                Some(v) => c.num_positive(
                    "actuator_lever_arm_m",
                    v,
                    tractor.front_half_track_m,
                    "metres from the centre line, at most the half track",
                ),
            },
        };
        c.done()?;
        Ok(s)
    }
}

impl RawImplement {
    pub(super) fn validate(&self, locate: &Locator<'_>) -> Result<Implement, ConfigError> {
        let c = Check::new(locate, "implement");
        let name = self.name.get_ref().trim().to_string();
        if name.is_empty() || name == "none" {
            c.note(locate.at(
                self.name.span(),
                "implement.name",
                "must be a non-empty name other than \"none\"".to_string(),
            ));
        }
        if name.len() > MAX_IMPLEMENT_NAME_BYTES || name.chars().any(char::is_control) {
            c.note(locate.at(
                self.name.span(),
                "implement.name",
                format!(
                    "{} bytes: an implement name has at most {MAX_IMPLEMENT_NAME_BYTES} bytes \
                     and no control characters",
                    name.len()
                ),
            ));
        }
        let mass_kg = c.num_positive("mass_kg", &self.mass_kg, 50_000.0, "kilograms");
        let cg = checked_cg(
            &c,
            [&self.cg_x_from_rear_axle_m, &self.cg_y_m, &self.cg_height_m],
            "metres above ground",
        );
        let imp = Implement {
            name,
            mass_kg,
            cg_x_from_rear_axle_m: cg[0],
            cg_y_m: cg[1],
            cg_height_m: cg[2],
            lift: None,
            payload: None,
        };
        let side = self.hitch.as_ref().map(|h| match h.get_ref().as_str() {
            "rear" => Some(HitchSide::Rear),
            "front" => Some(HitchSide::Front),
            other => {
                c.note(locate.at(
                    h.span(),
                    "implement.hitch",
                    format!("\"{other}\": must be \"rear\" or \"front\" (the hitch the implement rides on)"),
                ));
                None
            }
        });
        let lift = match (side, &self.lift_m) {
            (None, None) => {
                if let Some(x) = &self.lift_x_m {
                    c.note(c.fail(
                        "lift_x_m",
                        x,
                        "needs `hitch` and `lift_m`: the implement rides on no hitch".into(),
                    ));
                }
                None
            }
            (None, Some(l)) => {
                c.note(c.fail("lift_m", l, "needs `hitch = \"rear\"` or `\"front\"`: the hitch that lifts the implement".into()));
                None
            }
            (Some(_), None) => {
                let h = self.hitch.as_ref().expect("a side comes from a hitch key");
                c.note(locate.at(
                    h.span(),
                    "implement.hitch",
                    "needs `lift_m`: how far the implement's CG rises from hitch 0 % to 100 % (metres)".into(),
                ));
                None
            }
            (Some(side), Some(l)) => {
                let lift_m = c.num_range(
                    "lift_m",
                    l,
                    0.0,
                    true,
                    3.0,
                    "metres of CG rise from hitch 0 % to 100 %",
                );
                let lift_x_m = self.lift_x_m.as_ref().map_or(0.0, |x| {
                    c.num_range(
                        "lift_x_m",
                        x,
                        -3.0,
                        true,
                        3.0,
                        "metres the CG moves forward over the lift; negative rearward",
                    )
                });
                side.map(|hitch| Lift {
                    hitch,
                    lift_m,
                    lift_x_m,
                })
            }
        };
        let payload = self.payload.as_ref().map(|p| {
            let p = p.get_ref();
            let c = Check::new(locate, "implement.payload");
            let capacity_kg = c.num_positive(
                "capacity_kg",
                &p.capacity_kg,
                50_000.0,
                "kilograms when full",
            );
            let cg = checked_cg(
                &c,
                [&p.cg_x_from_rear_axle_m, &p.cg_y_m, &p.cg_height_m],
                "metres above ground, with the hitch at 0 %",
            );
            let payload = Payload {
                capacity_kg,
                cg_x_from_rear_axle_m: cg[0],
                cg_y_m: cg[1],
                cg_height_m: cg[2],
            };
            (payload, c.done())
        });
        let payload = match payload {
            None => None,
            Some((p, Ok(()))) => Some(p),
            Some((_, Err(e))) => {
                c.note(e);
                None
            }
        };
        let imp = Implement {
            lift,
            payload,
            ..imp
        };
        c.done()?;
        Ok(imp)
    }
}
