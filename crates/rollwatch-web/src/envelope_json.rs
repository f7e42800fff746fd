//! The drawn envelope for the page: β1 and β2 every degree of σ from −180° to +180°
//! (the page draws them as the terminal display does), with the implement and the
//! state it was drawn for. Pure.

use rollwatch_core::envelope::Envelope;

/// The page's envelope message (`event: envelope`, docs/web.md).
pub fn envelope_json(e: &Envelope, implement_names: &[String]) -> serde_json::Value {
    let sigma: Vec<f64> = (-180..=180).map(f64::from).collect();
    let finite = |v: f64| {
        if v.is_finite() {
            serde_json::Value::from(v)
        } else {
            serde_json::Value::Null
        }
    };
    let (b1, b2): (Vec<_>, Vec<_>) = sigma
        .iter()
        .map(|s| {
            let l = e.limits_at(*s);
            (finite(l.beta1_deg), finite(l.beta2_deg))
        })
        .unzip();
    let implement = e.meta.implement.clone().unwrap_or_else(|| "none".into());
    let state = e.meta.state.map(|st| {
        serde_json::json!({ "hitch_pct": finite(st.hitch_pct), "fill_pct": finite(st.fill_pct) })
    });
    serde_json::json!({
        "v": crate::cab_stream::STREAM_VERSION,
        "vehicle": e.meta.vehicle_name,
        "implement": implement,
        "configured_implements": implement_names,
        "model": format!("{:?}", e.meta.model),
        "state": state,
        "sigma_deg": sigma,
        "beta1_deg": b1,
        "beta2_deg": b2,
        "min_beta1_deg": finite(e.min_beta1().beta_deg),
        "min_beta2_deg": finite(e.min_beta2().beta_deg),
    })
}
