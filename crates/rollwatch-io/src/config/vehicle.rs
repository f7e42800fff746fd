//! The vehicle's tables (`[tractor]`, `[tyres]`, `[suspension]`, `[[implement]]`) and
//! the physics they must hold to: four wheels on the ground, tyres and springs that carry
//! the load.

use rollwatch_core::vehicle::{
    Heave, Implement, MassProperties, Suspension, Tractor, Tyres, VehicleConfig,
};

use super::MAX_IMPLEMENT_NAME_BYTES;
use super::check::Check;
use super::error::{ConfigError, Locator};
use super::raw::*;

/// Why the tyres cannot hold the tractor (model B/C), if they cannot.
pub(super) fn tyres_hold(
    tractor: &Tractor,
    tyres: &Tyres,
    implement: Option<&Implement>,
) -> Result<(), String> {
    let mass = MassProperties::combine(tractor, implement);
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
) -> Result<(), String> {
    let mass = MassProperties::combine(tractor, implement);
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
        check_support(&cfg.tractor, imp)?;
        if let Some(t) = &cfg.tyres {
            tyres_hold(&cfg.tractor, t, imp)?;
        }
        if let Some(s) = &cfg.suspension {
            suspension_holds(&cfg.tractor, cfg.tyres.as_ref(), s, imp)?;
        }
    }
    Ok(())
}

/// Why a CG is not supported on level ground, if it is not.
pub(super) fn check_support(
    tractor: &Tractor,
    implement: Option<&Implement>,
) -> Result<(), String> {
    let mass = MassProperties::combine(tractor, implement);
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
        let imp = Implement {
            name,
            mass_kg: c.num_positive("mass_kg", &self.mass_kg, 50_000.0, "kilograms"),
            cg_x_from_rear_axle_m: c.num_range(
                "cg_x_from_rear_axle_m",
                &self.cg_x_from_rear_axle_m,
                -20.0,
                true,
                20.0,
                "metres ahead of the rear axle; negative behind it",
            ),
            cg_y_m: c.num_range(
                "cg_y_m",
                &self.cg_y_m,
                -10.0,
                true,
                10.0,
                "metres, left positive",
            ),
            cg_height_m: c.num_positive(
                "cg_height_m",
                &self.cg_height_m,
                10.0,
                "metres above ground",
            ),
            lift: None,
            payload: None,
        };
        c.done()?;
        Ok(imp)
    }
}
