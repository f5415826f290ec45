//! The checks of a loaded scenario, in named pieces, each error located by file, line and field;
//! and the warnings for settings that are legal but will not do what they seem to say.

use swarm_core::Vec2;

use crate::{
    AreaSection, LOCAL_HOST, Loaded, MAX_CURRENT_MPS, MAX_FLEET_ENTRY, MAX_GPS_ERROR_M, MAX_OFFSET_M, MAX_OPERATOR_ENTRIES, MAX_WIND_MPS, ScenarioError, Shape, tcp_endpoint, valid_host_name,
};

impl Loaded {
    pub(crate) fn check_positive(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v > 0.0 && v.is_finite() { Ok(()) } else { Err(self.error(field, format!("must be positive, got {v}"))) }
    }

    pub(crate) fn check_non_negative(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v >= 0.0 && v.is_finite() { Ok(()) } else { Err(self.error(field, format!("must not be negative, got {v}"))) }
    }

    /// The checks of an `[area]`-like table at dotted path `at`: `[area]` and each plan leg's.
    pub(crate) fn validate_area(&self, a: &AreaSection, at: &str) -> Result<(), ScenarioError> {
        let field = |name: &str| format!("{at}.{name}");
        let only_for =
            |name: &str, present: bool, shape: &str| -> Result<(), ScenarioError> { if present { Err(self.error(&field(name), format!("only applies to shape = \"{shape}\""))) } else { Ok(()) } };
        if a.shape != Shape::Peanut {
            only_for("r0_m", a.r0_m.is_some(), "peanut")?;
            only_for("alpha", a.alpha.is_some(), "peanut")?;
            only_for("omega_rad_per_s", a.omega_rad_per_s.is_some(), "peanut")?;
        }
        if a.shape != Shape::Disk {
            only_for("radius_m", a.radius_m.is_some(), "disk")?;
        }
        if a.shape != Shape::Polygon {
            only_for("vertices_m", a.vertices_m.is_some(), "polygon")?;
        }
        // An area larger than the local frame's reach makes no metric (its surface overflows:
        // `r0_m = 1e308` once gave a P_C of NaN).
        for (name, size) in [("r0_m", a.r0_m), ("radius_m", a.radius_m)] {
            if let Some(r) = size {
                self.check_positive(&field(name), r)?;
                if r > MAX_OFFSET_M {
                    return Err(self.error(&field(name), format!("must be at most {} km (the local frame's reach), got {r}", MAX_OFFSET_M / 1000.0)));
                }
            }
        }
        if let Some(alpha) = a.alpha {
            if !(0.0..=2.0).contains(&alpha) {
                return Err(self.error(&field("alpha"), format!("must be in [0, 2], got {alpha}")));
            }
            if a.omega_rad_per_s.is_some() {
                return Err(self.error(&field("alpha"), "give either a fixed alpha or omega_rad_per_s, not both"));
            }
        }
        if let Some(omega) = a.omega_rad_per_s {
            self.check_non_negative(&field("omega_rad_per_s"), omega)?;
        }
        self.check_angle(&field("axis_deg"), a.axis_deg)?;
        self.check_point(&field("center_m"), a.center_m)?;
        for (i, v) in a.vertices_m.iter().flatten().enumerate() {
            self.check_point(&format!("{at}.vertices_m.{i}"), *v)?;
        }
        Ok(())
    }

    /// A point of the local frame: within [`MAX_OFFSET_M`] of the site's origin on both axes.
    pub(crate) fn check_point(&self, field: &str, p: [f64; 2]) -> Result<(), ScenarioError> {
        if p.iter().all(|c| c.is_finite() && c.abs() <= MAX_OFFSET_M) {
            Ok(())
        } else {
            Err(self.error(field, format!("must be within {} km of the site's origin (the local frame's reach), got [{}, {}]", MAX_OFFSET_M / 1000.0, p[0], p[1])))
        }
    }

    pub(crate) fn check_angle(&self, field: &str, deg: f64) -> Result<(), ScenarioError> {
        if deg.is_finite() && deg.abs() <= 360.0 { Ok(()) } else { Err(self.error(field, format!("must be an angle in [-360, 360] degrees, got {deg}"))) }
    }

    /// The site, `[run]`, `[mission]`'s timing and `[agent]`, then each part of the scenario.
    pub(crate) fn validate_run(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        match (s.site.origin_lat_deg, s.site.origin_lon_deg) {
            (Some(lat), _) if !(-90.0..=90.0).contains(&lat) => return Err(self.error("site.origin_lat_deg", format!("must be in [-90, 90], got {lat}"))),
            (_, Some(lon)) if !(-180.0..=180.0).contains(&lon) => return Err(self.error("site.origin_lon_deg", format!("must be in [-180, 180], got {lon}"))),
            (Some(_), None) => return Err(self.error("site.origin_lat_deg", "give origin_lon_deg too")),
            (None, Some(_)) => return Err(self.error("site.origin_lon_deg", "give origin_lat_deg too")),
            _ => {}
        }
        if let Some(r) = &s.run {
            positive("run.duration_s", r.duration_s)?;
            if !(1.0..=1000.0).contains(&r.tick_hz) {
                return Err(self.error("run.tick_hz", format!("must be 1 to 1000 Hz (the hulls take ten steps a tick: a longer tick outruns the thrust and the waves), got {}", r.tick_hz)));
            }
            positive("run.grace_s", r.grace_s)?;
            if let Some(s) = r.startup_s {
                positive("run.startup_s", s)?;
            }
            positive("run.metrics_hz", r.metrics_hz)?;
            if let Some(hz) = r.detail_hz {
                positive("run.detail_hz", hz)?;
                if hz > r.tick_hz {
                    return Err(self.error("run.detail_hz", format!("must not exceed run.tick_hz ({} Hz): the recording draws a buoy at most once a tick, got {hz}", r.tick_hz)));
                }
            }
            if let Some(text) = &r.start_utc {
                crate::schema::parse_start_utc(text).map_err(|e| self.error("run.start_utc", e))?;
            }
            if let Some(from) = r.metrics_from_s {
                non_negative("run.metrics_from_s", from)?;
                if from >= r.duration_s {
                    return Err(self.error("run.metrics_from_s", format!("must be before the run's end ({} s)", r.duration_s)));
                }
            }
            if s.fleet.is_empty() {
                return Err(self.error("fleet", "a run needs at least one [[fleet]] entry"));
            }
        }
        if let Some(r) = &s.run
            && s.agent.control_hz > r.tick_hz
        {
            return Err(
                self.error("agent.control_hz", format!("must not exceed run.tick_hz ({} Hz): the agent runs one cycle a tick, so it cannot control faster, got {}", r.tick_hz, s.agent.control_hz))
            );
        }
        if let Some(r) = &s.run
            && s.agent.beacon_hz > r.tick_hz
        {
            return Err(self.error("agent.beacon_hz", format!("must not exceed run.tick_hz ({} Hz): a buoy sends at most one beacon a tick, got {}", r.tick_hz, s.agent.beacon_hz)));
        }
        non_negative("mission.start_s", s.mission.start_s)?;
        positive("mission.rebroadcast_s", s.mission.rebroadcast_s)?;
        positive("agent.control_hz", s.agent.control_hz)?;
        positive("agent.beacon_hz", s.agent.beacon_hz)?;
        positive("agent.neighbour_expiry_s", s.agent.neighbour_expiry_s)?;
        self.validate_fleet()?;
        self.validate_world()?;
        self.validate_serial()?;
        self.validate_plan_and_expectations()?;
        self.validate_radio()?;
        self.validate_security()?;
        self.validate_operator()
    }

    /// `[[operator]]`: each entry's command and its parameters, against the fleet and the run.
    pub(crate) fn validate_operator(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        if s.operator.len() > MAX_OPERATOR_ENTRIES {
            return Err(self.error("operator", format!("{} entries, more than the {MAX_OPERATOR_ENTRIES} a run takes", s.operator.len())));
        }
        for (i, e) in s.operator.iter().enumerate() {
            self.check_operator_entry(e, &format!("operator.{i}"))?;
        }
        Ok(())
    }

    /// One operator command, wherever it comes from (the scenario, `ctl`'s socket, a replayed
    /// `operator.toml`), by the one check: its form, its time and whom it acts on, its area as an
    /// `[area]` and its point within the local frame's reach. What a run takes, it writes, and
    /// what it writes replays.
    pub fn check_operator_entry(&self, e: &crate::operator::OperatorEntry, at: &str) -> Result<(), ScenarioError> {
        let duration_s = self.scenario.run.as_ref().map_or(f64::INFINITY, |r| r.duration_s);
        e.check(self.fleet_size(), duration_s).map_err(|(field, message)| self.error(&format!("{at}.{field}"), message))?;
        if let Some(a) = &e.area {
            self.validate_area(a, &format!("{at}.area"))?;
            self.area_target(a, &format!("{at}.area"), None)?;
        }
        if let Some(c) = e.center_m {
            self.check_point(&format!("{at}.center_m"), c)?;
        }
        Ok(())
    }

    /// Each `[[fleet]]` entry: its size, where it starts, its overrides.
    pub(crate) fn validate_fleet(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        for (i, f) in s.fleet.iter().enumerate() {
            let at = |field: &str| format!("fleet.{i}.{field}");
            if f.count < 1 {
                return Err(self.error(&at("count"), format!("must be at least 1, got {}", f.count)));
            }
            // Far beyond any host (`orchestrator run` checks the host's own limit before it starts),
            // and small enough that fleet sizes add up without overflow.
            if f.count > MAX_FLEET_ENTRY {
                return Err(self.error(&at("count"), format!("must be at most {MAX_FLEET_ENTRY}, got {}", f.count)));
            }
            if f.launch.is_some() {
                return Err(self.error(&at("launch"), "names a launch point of a site file: needs [site] geojson"));
            }
            match (&f.positions_m, &f.launch_m) {
                (Some(p), None) if p.len() != f.count => {
                    return Err(self.error(&at("positions_m"), format!("lists {} positions for count = {}", p.len(), f.count)));
                }
                (Some(_), Some(_)) => return Err(self.error(&at("launch_m"), "give positions_m or launch_m, not both")),
                (None, None) => return Err(self.error(&at("count"), "needs positions_m, launch_m or (a site file's launch point) launch")),
                _ => {}
            }
            positive(&at("spacing_m"), f.spacing_m)?;
            for (k, p) in f.positions_m.iter().flatten().enumerate() {
                self.check_point(&format!("fleet.{i}.positions_m.{k}"), *p)?;
            }
            if let Some(p) = f.launch_m {
                self.check_point(&at("launch_m"), p)?;
            }
            if let Some(h) = f.heading_deg {
                self.check_angle(&at("heading_deg"), h)?;
            }
            if let Some(v) = f.max_speed_mps {
                positive(&at("max_speed_mps"), v)?;
            }
            if let Some(v) = f.battery_wh {
                positive(&at("battery_wh"), v)?;
            }
            if let Some(v) = f.drag_quadratic_n_s2_per_m2 {
                positive(&at("drag_quadratic_n_s2_per_m2"), v)?;
            }
            if let Some(v) = f.added_mass_kg {
                positive(&at("added_mass_kg"), v)?;
            }
        }
        Ok(())
    }

    /// `[world]`: GPS, compass, wind and current.
    pub(crate) fn validate_serial(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario.serial;
        for (field, baud) in [("serial.nmea_baud", s.nmea_baud), ("serial.motor_baud", s.motor_baud)] {
            if !swarm_core::serial::BAUD_RATES.contains(&baud) {
                return Err(self.error(field, format!("{baud} is not one of {:?}", swarm_core::serial::BAUD_RATES)));
            }
        }
        for (field, f) in [("serial.garbled", s.garbled), ("serial.dropped", s.dropped)] {
            if !(0.0..=1.0).contains(&f) {
                return Err(self.error(field, format!("a fraction of the sentences, in [0, 1]; got {f}")));
            }
        }
        if s.garbled + s.dropped > 1.0 {
            return Err(self.error("serial.dropped", format!("garbled and dropped add up to more than every sentence: {} + {}", s.garbled, s.dropped)));
        }
        self.check_positive("serial.watchdog_s", s.watchdog_s)?;
        self.check_positive("serial.status_hz", s.status_hz)?;
        Ok(())
    }

    /// `[hosts]`: names, the endpoint, the split and the timeout.
    pub(crate) fn validate_hosts(&self) -> Result<(), ScenarioError> {
        let h = &self.scenario.hosts;
        let mut seen = std::collections::BTreeSet::new();
        for (i, name) in h.remote.iter().enumerate() {
            let field = format!("hosts.remote.{i}");
            if !valid_host_name(name) || name == LOCAL_HOST {
                return Err(self.error(&field, format!("{name:?} is not a host name: letters, digits, '-' and '_', at most 64, and not \"{LOCAL_HOST}\"")));
            }
            if !seen.insert(name) {
                return Err(self.error(&field, format!("host {name:?} is named twice")));
            }
        }
        if tcp_endpoint(&h.listen).is_none() {
            return Err(self.error("hosts.listen", format!("{:?} is not tcp/ADDR:PORT (with a port below 65535: the radio takes the next)", h.listen)));
        }
        self.check_positive("hosts.join_timeout_s", h.join_timeout_s)?;
        if h.key_file.is_some() && h.remote.is_empty() {
            return Err(self.error("hosts.key_file", "a key for hosts, but hosts.remote names none"));
        }
        if h.launch == crate::HostLaunch::Srun && h.remote.is_empty() {
            return Err(self.error("hosts.launch", "\"srun\" starts the daemons of the hosts in hosts.remote, which names none"));
        }
        if !h.buoys.is_empty() {
            for name in h.buoys.keys() {
                if name != LOCAL_HOST && !h.remote.contains(name) {
                    return Err(self.error(&format!("hosts.buoys.{name}"), format!("{name:?} is not in hosts.remote (nor \"{LOCAL_HOST}\")")));
                }
            }
            for name in std::iter::once(LOCAL_HOST).chain(h.remote.iter().map(String::as_str)) {
                if !h.buoys.contains_key(name) {
                    return Err(self.error("hosts.buoys", format!("gives no count for {name:?}: give every host's, or none for an even split")));
                }
            }
            let total: usize = h.buoys.values().sum();
            if self.scenario.run.is_some() && total != self.fleet_size() {
                return Err(self.error("hosts.buoys", format!("places {total} buoys; the fleet has {}", self.fleet_size())));
            }
        }
        Ok(())
    }

    pub(crate) fn validate_world(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        let g = &s.world.gps;
        positive("world.gps.rate_hz", g.rate_hz)?;
        non_negative("world.gps.noise_m", g.noise_m)?;
        non_negative("world.gps.bias_m", g.bias_m)?;
        for (field, v) in [("world.gps.noise_m", g.noise_m), ("world.gps.bias_m", g.bias_m), ("world.gps.antenna_height_m", g.antenna_height_m)] {
            if v > MAX_GPS_ERROR_M {
                return Err(self.error(field, format!("must be at most {MAX_GPS_ERROR_M} m (a receiver that far off has no fix), got {v}")));
            }
        }
        positive("world.gps.bias_time_s", g.bias_time_s)?;
        non_negative("world.gps.latency_s", g.latency_s)?;
        non_negative("world.gps.velocity_noise_mps", g.velocity_noise_mps)?;
        non_negative("world.gps.dropouts_per_hour", g.dropouts_per_hour)?;
        positive("world.gps.dropout_mean_s", g.dropout_mean_s)?;
        non_negative("world.gps.antenna_height_m", g.antenna_height_m)?;
        for (i, [a, b]) in g.outages_s.iter().enumerate() {
            if !(*a >= 0.0 && a < b && b.is_finite()) {
                return Err(self.error(&format!("world.gps.outages_s.{i}"), format!("an outage [{a}, {b}] must start at 0 s or later, before it ends")));
            }
        }
        non_negative("world.compass.noise_deg", s.world.compass.noise_deg)?;
        non_negative("world.compass.bias_deg", s.world.compass.bias_deg)?;
        let w = &s.world.wind;
        non_negative("world.wind.speed_mps", w.speed_mps)?;
        non_negative("world.wind.gust_mps", w.gust_mps)?;
        for (field, v) in [("world.wind.speed_mps", w.speed_mps), ("world.wind.gust_mps", w.gust_mps)] {
            if v > MAX_WIND_MPS {
                return Err(self.error(field, format!("must be at most {MAX_WIND_MPS} m/s (beyond the strongest gust ever measured), got {v}")));
            }
        }
        positive("world.wind.gust_time_s", w.gust_time_s)?;
        if !(0.0..=0.1).contains(&w.surface_drift) {
            return Err(self.error("world.wind.surface_drift", format!("must be in [0, 0.1], got {}", w.surface_drift)));
        }
        self.check_angle("world.wind.towards_deg", w.towards_deg)?;
        let waves = &s.world.waves;
        if let Some(fetch_m) = waves.fetch_m {
            for (field, set) in [("hs_m", waves.hs_m.is_some()), ("tp_s", waves.tp_s.is_some())] {
                if set {
                    return Err(self.error(&format!("world.waves.{field}"), "set either hs_m and tp_s, or fetch_m (the sea [world.wind] raises over it), not both"));
                }
            }
            positive("world.waves.fetch_m", fetch_m)?;
            if w.speed_mps == 0.0 {
                return Err(self.error("world.waves.fetch_m", "a sea raised over a fetch needs a wind: [world.wind] speed_mps is 0 (set it, or hs_m and tp_s instead)"));
            }
        } else if waves.hs_m.is_some() != waves.tp_s.is_some() {
            let missing = if waves.hs_m.is_some() { "tp_s" } else { "hs_m" };
            return Err(self.error(&format!("world.waves.{missing}"), "a sea needs both hs_m (its significant height, m) and tp_s (its peak period, s), or fetch_m instead"));
        }
        let sea = waves.config(w);
        if let Err((field, why)) = sea.check() {
            // A sea grown from the wind is blamed on what the file set: the fetch (or the wind),
            // never a height or a period it does not name.
            let grown = waves.fetch_m.is_some() && matches!(field, "hs_m" | "tp_s") && !(field == "tp_s" && waves.tp_s.is_some());
            return Err(match grown {
                true => self.error(
                    "world.waves.fetch_m",
                    format!("the sea a {} m/s wind raises over {} m (Hs {:.3} m, Tp {:.3} s) is outside the model: {field} {why}", w.speed_mps, waves.fetch_m.unwrap_or(0.0), sea.hs_m, sea.tp_s),
                ),
                false => self.error(&format!("world.waves.{field}"), why),
            });
        }
        let c = &s.world.current;
        non_negative("world.current.gyre_radius_m", c.gyre_radius_m)?;
        self.check_point("world.current.gyre_center_m", c.gyre_center_m)?;
        for (field, v) in [("world.current.drift_mps", (c.drift_mps[0].hypot(c.drift_mps[1]))), ("world.current.gyre_speed_mps", c.gyre_speed_mps.abs())] {
            if !(v <= MAX_CURRENT_MPS) {
                return Err(self.error(field, format!("must be at most {MAX_CURRENT_MPS} m/s (faster than any buoy), got {v}")));
            }
        }
        Ok(())
    }

    /// The mission plan's order, the speed trial, and `[[expect]]`.
    pub(crate) fn validate_plan_and_expectations(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        let mut previous = s.mission.start_s;
        for (i, leg) in s.mission.plan.iter().enumerate() {
            if !(leg.at_s > previous) {
                return Err(self.error(&format!("mission.plan.{i}.at_s"), format!("legs must come in order, after {previous} s; got {}", leg.at_s)));
            }
            previous = leg.at_s;
        }
        if let Some(t) = &s.trial {
            positive("trial.course_m", t.course_m)?;
        }
        let partitioned = s.radio.events.iter().any(|e| matches!(e, radio_model::Event::Partition { .. }));
        for (i, e) in s.expect.iter().enumerate() {
            if e.metric == crate::expect::Metric::ReconnectS && !partitioned {
                return Err(self.error(&format!("expect.{i}.metric"), "reconnect_s needs a partition in [[radio.events]]"));
            }
            non_negative(&format!("expect.{i}.value"), e.value)?;
            for (name, t) in [("from_s", e.from_s), ("until_s", e.until_s)] {
                if let Some(t) = t {
                    non_negative(&format!("expect.{i}.{name}"), t)?;
                }
            }
            if let (Some(a), Some(b)) = (e.from_s, e.until_s)
                && a >= b
            {
                return Err(self.error(&format!("expect.{i}.until_s"), format!("must be after from_s: the window [{a}, {b}) must start before it ends")));
            }
        }
        Ok(())
    }

    /// `[radio]`: the model, its parameters and its scripted events.
    pub(crate) fn validate_radio(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        if let Some(r) = s.radio.range_m {
            non_negative("radio.range_m", r)?;
        }
        if let Some(r) = s.radio.station_range_m {
            non_negative("radio.station_range_m", r)?;
        }
        non_negative("radio.latency_s", s.radio.latency_s)?;
        self.check_point("radio.ground_station_m", self.ground_station_m())?;
        s.radio.physical.check().map_err(|(field, message)| self.error(&format!("radio.physical.{field}"), message))?;
        for (field, set) in [("radio.range_m", s.radio.range_m.is_some()), ("radio.station_range_m", s.radio.station_range_m.is_some())] {
            if s.radio.model == radio_model::ModelKind::Physical && set {
                return Err(self.error(field, "only applies to model = \"simple\"; the physical model's range follows from its link budget"));
            }
        }
        let names: Vec<String> = (0..self.fleet_size()).map(|i| format!("b{i}")).chain(["gs".to_owned()]).collect();
        for (i, e) in s.radio.events.iter().enumerate() {
            let at = |f: &str| format!("radio.events.{i}.{f}");
            let (from, until) = e.window();
            non_negative(&at("from_s"), from)?;
            if !(until > from) {
                return Err(self.error(&at("until_s"), format!("must be after from_s: the window [{from}, {until}) must start before it ends")));
            }
            match e {
                radio_model::Event::Loss { value, to, .. } => {
                    for (name, v) in std::iter::once(("value", value)).chain(to.iter().map(|t| ("to", t))) {
                        if !(0.0..=1.0).contains(v) {
                            return Err(self.error(&at(name), format!("a loss probability must be in [0, 1], got {v}")));
                        }
                    }
                }
                radio_model::Event::Latency { value, to, .. } => {
                    for (name, v) in std::iter::once(("value", value)).chain(to.iter().map(|t| ("to", t))) {
                        non_negative(&at(name), *v)?;
                    }
                }
                radio_model::Event::Attenuation { value, to, .. } => {
                    non_negative(&at("value"), *value)?;
                    if let Some(to) = to {
                        non_negative(&at("to"), *to)?;
                    }
                }
                radio_model::Event::Jam { radius_m, center_m, .. } => {
                    positive(&at("radius_m"), *radius_m)?;
                    self.check_point(&at("center_m"), *center_m)?;
                }
                radio_model::Event::Partition { groups, .. } => {
                    for n in groups.iter().flatten() {
                        if !names.contains(n) {
                            return Err(self.error(&at("groups"), format!("no radio node {n:?}: buoys are b0 to b{}, the ground station gs", names.len() - 2)));
                        }
                    }
                }
            }
        }
        if !(0.0..=1.0).contains(&s.radio.loss) {
            return Err(self.error("radio.loss", format!("must be in [0, 1], got {}", s.radio.loss)));
        }
        Ok(())
    }

    /// `[security]`: keys that parse.
    pub(crate) fn validate_security(&self) -> Result<(), ScenarioError> {
        let s = &self.scenario;
        let sec = &s.security;
        if let Some(k) = &sec.swarm_key {
            swarm_core::auth::SwarmKey::from_hex(k).map_err(|e| self.error("security.swarm_key", e.to_string()))?;
        }
        if let Some(k) = &sec.mission_signing_key {
            swarm_core::auth::MissionSigner::from_hex(k).map_err(|e| self.error("security.mission_signing_key", e.to_string()))?;
        }
        if let Some(k) = &sec.mission_public_key {
            swarm_core::auth::MissionVerifier::from_hex(k).map_err(|e| self.error("security.mission_public_key", e.to_string()))?;
        }
        Ok(())
    }

    /// What the run will do differently from what a setting seems to say.
    pub(crate) fn warnings(&self) -> Vec<String> {
        let s = &self.scenario;
        let mut out = Vec::new();
        let sec = &s.security;
        if let Some(public) = &sec.mission_public_key {
            let matches = sec.mission_signing_key.as_ref().and_then(|k| swarm_core::auth::MissionSigner::from_hex(k).ok()).map(|k| k.verifier().to_hex());
            if matches.as_deref() != Some(public.trim()) {
                out.push(self.error("security.mission_public_key", "is not the ground station's signing key's: every buoy will reject every mission").to_string());
            }
        }
        if let Some(site) = &self.site {
            let on_land = |p: [f64; 2]| !site.water.contains(Vec2::from(p));
            for (i, f) in s.fleet.iter().enumerate() {
                for (k, p) in f.launch_m.iter().chain(f.positions_m.iter().flatten()).enumerate() {
                    if on_land(*p) {
                        let field = if f.launch_m.is_some() { format!("fleet.{i}.launch_m") } else { format!("fleet.{i}.positions_m.{k}") };
                        out.push(self.error(&field, format!("[{:.1}, {:.1}] is not on the site's water: its buoys will be aground from the start", p[0], p[1])).to_string());
                    }
                }
            }
            if let Some(a) = &s.area
                && on_land(a.center_m)
                && a.vertices_m.is_none()
            {
                out.push(self.error("area.center_m", "the area's centre is not on the site's water (`orchestrator preflight` checks the whole area)").to_string());
            }
        }
        if let Some(r) = &s.run {
            let tick_s = 1.0 / r.tick_hz;
            if s.radio.model == radio_model::ModelKind::Simple && s.radio.latency_s < tick_s {
                out.push(
                    self.error(
                        "radio.latency_s",
                        format!("{} s is below one tick ({tick_s} s): a message sent at one tick is delivered at the next at the earliest, so every message will take {tick_s} s", s.radio.latency_s),
                    )
                    .to_string(),
                );
            }
        }
        out
    }

    /// Every check of a loaded scenario (again, after a program changed it: `degrade`).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_run()?;
        self.validate_hosts()?;
        let s = &self.scenario;
        let a = self.area()?;
        let positive = |field: &str, v: f64| self.check_positive(field, v);
        let non_negative = |field: &str, v: f64| self.check_non_negative(field, v);
        self.validate_area(a, "area")?;
        for (i, leg) in s.mission.plan.iter().enumerate() {
            self.validate_area(&leg.area, &format!("mission.plan.{i}.area"))?;
        }
        self.legs()?;
        if let Some(r) = s.metrics.sensing_radius_m {
            positive("metrics.sensing_radius_m", r)?;
            if r > MAX_OFFSET_M {
                return Err(self.error("metrics.sensing_radius_m", format!("must be at most {} km, got {r}", MAX_OFFSET_M / 1000.0)));
            }
        }
        if let Some(sw) = &s.sweep {
            if sw.n < 1 {
                return Err(self.error("sweep.n", format!("must be at least 1, got {}", sw.n)));
            }
            positive("sweep.v0_mps", sw.v0_mps)?;
            positive("sweep.fast_factor", sw.fast_factor)?;
            if sw.omega_bar.is_empty() {
                return Err(self.error("sweep.omega_bar", "must list at least one frequency"));
            }
            for w in &sw.omega_bar {
                positive("sweep.omega_bar", *w)?;
            }
            if sw.rho_f.is_empty() {
                return Err(self.error("sweep.rho_f", "must list at least one fraction"));
            }
            for rho in &sw.rho_f {
                if !(0.0..=1.0).contains(rho) {
                    return Err(self.error("sweep.rho_f", format!("must be in [0, 1], got {rho}")));
                }
            }
            if sw.seeds.is_empty() {
                return Err(self.error("sweep.seeds", "must list at least one seed"));
            }
            let p = &sw.protocol;
            positive("sweep.protocol.dt", p.dt)?;
            non_negative("sweep.protocol.warmup", p.warmup)?;
            non_negative("sweep.protocol.warmup_periods", p.warmup_periods)?;
            non_negative("sweep.protocol.window", p.window)?;
            non_negative("sweep.protocol.window_periods", p.window_periods)?;
            if p.window <= 0.0 && p.window_periods <= 0.0 {
                return Err(self.error("sweep.protocol.window", "window and window_periods cannot both be zero"));
            }
            for (field, v) in [("sweep.protocol.steps_per_period", p.steps_per_period), ("sweep.protocol.samples_per_period", p.samples_per_period), ("sweep.protocol.min_samples", p.min_samples)] {
                if v < 1 {
                    return Err(self.error(field, "must be at least 1"));
                }
            }
            if p.max_samples < p.min_samples {
                return Err(self.error("sweep.protocol.max_samples", "must be at least min_samples"));
            }
        }
        Ok(())
    }
}
