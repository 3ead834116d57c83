"""The protocol's config sections: the learning walks (:class:`WalkConfig`, spec section 5) and the
homing test (:class:`HomingConfig`, spec section 7), with the spec's defaults.

Sections of :class:`neuroant.config.ModelConfig` (import them from there); in a file of their own
beside the brain's sections, which :mod:`neuroant.config` holds. ``walks.visual_compass`` and
``homing.visual_compass`` name compasses of :mod:`neuroant.sim.compass`, checked here for their
shape only.
"""

from __future__ import annotations

from dataclasses import dataclass

from neuroant.config_fields import MAX_KC, MAX_RELEASE_LIST, MAX_STEPS, config_field

#: Cap of ``walks.first_planned_steps`` (see its doc): 100x the paper's 93.
MAX_FIRST_PLANNED_STEPS = 10_000


@dataclass
class WalkConfig:
    """The learning-walk protocol and the per-walk table (spec section 5)."""

    # planned steps grow ~2.2x per walk (adaptive schedule): walk 12 plans ~1e6 steps per agent (reproduce
    # itself analyses at most 8 walks and says so)
    n_walks: int = config_field(4, "learning walks per agent", min=1, max=12)
    step_m: float = config_field(0.01, "step length U", min=0.0, min_exclusive=True)
    start_offset_m: float = config_field(0.001, "start this far from the nest", min=0.0)
    start_heading_step_deg: float = config_field(
        15.0, "start heading: a random multiple of this", min=0.0, min_exclusive=True
    )
    nest_radius_m: float = config_field(
        0.02, "a walk ends at the nest inside this radius ...", min=0.0, min_exclusive=True
    )
    end_fraction: float = config_field(
        0.2, "... once fewer than this fraction of the planned steps remain", min=0.0, max=1.0
    )
    # a walk records up to fail_factor x planned steps; 1e6 grew to 24 GB before the kernel killed it
    fail_factor: float = config_field(2.0, "a walk fails after fail_factor x planned steps", min=1.0, max=10.0)
    random_steps_in_homing: bool = config_field(False, "whether random steps continue in the homing phase")
    schedule: str = config_field(
        "adaptive",
        "'adaptive' (the code: from the previous walk's actual steps and scans) or 'closed_form' (the paper)",
        choices=("adaptive", "closed_form"),
    )
    first_planned_steps: int = config_field(
        93,
        f"planned steps of walk 1; at most {MAX_FIRST_PLANNED_STEPS} (100x the paper's: later walks grow ~15x "
        "and every step is recorded per agent, so more would exhaust memory)",
        min=1,
        max=MAX_FIRST_PLANNED_STEPS,
    )
    first_scan_interval: int = config_field(20, "walk 1: a pirouette every this many steps", min=1)
    planned_factor: list = config_field([2.5, 2.2, 2.25], "adaptive: N_k = int(factor x walk k-1's actual steps)")
    scan_factor: list = config_field(
        [2.0, 1.25, 0.8], "adaptive: S_k = factor x walk k-1's scans; interval = ceil(N_k / S_k)"
    )
    growth_g: float = config_field(
        0.912, "closed form: N_j = N_1 exp(g (j - 1)); default fitted to the reference run 90/271/732/1388", min=0.0
    )
    mean_scans: list = config_field(
        [4.0, 9.0, 14.0, 10.0],
        "closed form: S_j, mean scans on walk j (the reference run's counts; replace with field data)",
    )
    max_distance_m: list = config_field([0.12, 0.65, 1.00, 1.90], "D_k, the walk's expected maximum distance")
    kappa: list = config_field([30.0, 30.0, 30.0, 15.0], "von Mises concentration kappa_k")
    sigma_m: list = config_field([0.18, 0.18, 0.18, 0.14], "odour sigma_k")
    p_random: list = config_field([0.70, 0.92, 0.96, 0.92], "random-step probability p_k")
    homing_fraction: list = config_field(
        [0.23, 0.20, 0.25, 0.35], "homing phase once remaining steps < rho_k x planned"
    )
    scan_rate_factor: float = config_field(
        1.0, "pirouette rate multiplier (reduced vision: 0.25)", min=0.0, min_exclusive=True
    )
    # model variants (neuroant.sim.snapshot_walks); the defaults are the spec's walks
    visual_compass: str = config_field(
        "probe",
        "theta_V during the walks, by name in the compass registry (neuroant.sim.compass):"
        " 'probe' (the spec) or 'rotational' (the nest-facing memory of homing.compass_*, "
        "learning each pirouette's nest-facing view as the walk goes: snapshot-walks)",
    )
    visual_familiarity: str = config_field(
        "spec",
        "F_V during the walks: 'spec' (1 - r_mbon / (familiarity_scale n_kc)) or "
        "'normalised' (the compass's scan between familiar_ref and novel_ref, Le Moel & "
        "Wystrach 2020)",
        choices=("spec", "normalised"),
    )
    familiar_ref: float = config_field(
        0.0, "normalised F_V: the familiar reference (0 = a stored view itself)", min=0.0
    )
    novel_ref: float = config_field(
        0.0, "normalised F_V: the novel reference (0 = the scan's worst heading at the agent)", min=0.0
    )
    # learning along the walk (neuroant.sim.view_storage): when the nest-facing memory stores a view
    store_views: str = config_field(
        "pirouettes",
        "when the nest-facing memory stores a view (facing home by PI): 'pirouettes' (the spec), "
        "'pi-facing' (also every store_every_m of path) or 'lookbacks' (also at random, on average "
        "every store_every_m of path)",
        choices=("pirouettes", "pi-facing", "lookbacks"),
    )
    store_every_m: float = config_field(
        0.05,
        "pi-facing / lookbacks: path between stored views (rounded to whole steps, at least one)",
        min=0.0,
        min_exclusive=True,
        max=100.0,
    )
    # a bound as a typo guard: MAX_STEPS views x 36 x 10 px x 4 B = 14 MB per agent and walk (snapshots)
    max_views: int = config_field(
        0,
        "at most this many nest-facing views stored per walk and agent, the first ones (0 = no cap)",
        min=0,
        max=MAX_STEPS,
    )

    def per_walk(self, name: str, k: int) -> float:
        """Walk ``k``'s (0-based) value of a per-walk list; the last entry repeats for later walks."""
        values = getattr(self, name)
        return float(values[min(k, len(values) - 1)])


@dataclass
class HomingConfig:
    """The homing test (spec section 7). Choices are ours; see the docs for the reasons."""

    distances_m: list = config_field([1, 2, 3, 4, 5, 6, 7, 8], "release distances", max_len=MAX_RELEASE_LIST)
    directions_deg: list = config_field(
        [0, 45, 90, 135, 180, 225, 270, 315], "release directions", max_len=MAX_RELEASE_LIST
    )
    step_m: float = config_field(0.05, "homing step length (5 U: the test covers 8 m)", min=0.0, min_exclusive=True)
    max_steps: int = config_field(400, "step budget (20 m of path: 2.5 x the farthest release)", min=1, max=MAX_STEPS)
    success_radius_m: float = config_field(
        0.25, "success: reaching this distance from the nest", min=0.0, min_exclusive=True
    )
    kappa: float = config_field(30.0, "von Mises heading noise on homing steps", min=0.0)
    near_max_m: float = config_field(4.0, "'near' releases are at most this far", min=0.0)
    grid_spacing_m: float = config_field(
        0.1, "view-grid spacing for the homing test (amplitudes, compass views) and heat maps (0 = render)", min=0.0
    )
    visual_signal: str = config_field(
        "novelty",
        "what the visual compass minimises over its probes: 'novelty' (r_mbon, the spec's rule) or "
        "'normalised' (r_mbon / active KCs: the mean KC->MBON weight of the firing KCs)",
        choices=("novelty", "normalised"),
    )
    mbon_noise_sd: float = config_field(
        0.0, "s.d. of Gaussian noise on each probe's r_mbon while homing (MBON rate noise, r_mbon units)", min=0.0
    )
    # every probe distance is a render per direction, walker and step
    probe_distances_m: list = config_field(
        [1.0, 2.0, 4.0],
        "probe compass: visual probe distances while homing; theta_V minimises each direction's signal summed "
        "over them (the walks' single 0.1 m probe loses the learned gradient in view-to-view KC variation at 1-8 m)",
        max_len=64,
    )
    visual_compass: str = config_field(
        "rotational",
        "theta_V while homing, by name in the compass registry "
        "(neuroant.sim.compass): 'rotational' (scan headings against nest-facing snapshots), "
        "'probe' (lowest-novelty probe) or 'temporal' (MBON change per step)",
    )
    # the view is 1 px per degree at most (the panorama's resolution); the snapshot memory keeps
    # every pirouette's view (pixels x 8 B per view) and its wiring draw is pixels x compass_n_kc
    compass_view: list = config_field(
        [36, 10],
        "rotational compass: the snapshot's width and height, pixels (the authors' 36 x 10)",
        length=2,
        min=1,
        max=360,
    )
    compass_interpolation: str = config_field(
        "area", "rotational compass: cv2.resize interpolation, 'area' or 'linear'", choices=("area", "linear")
    )
    compass_memory: str = config_field(
        "snapshots",
        "rotational compass: 'snapshots' (every view kept; smallest image "
        "difference) or 'mushroom_body' (the authors' KC memory)",
        choices=("snapshots", "mushroom_body"),
    )
    compass_opponent: bool = config_field(
        False,
        "rotational compass: also store the anti-nest view (+180 deg) at every stored "
        "spot in a second memory; novelty = attractive - repulsive (Le Moel & Wystrach 2020; "
        "opponent-walks)",
    )
    compass_n_kc: int = config_field(
        40000, "rotational compass: KCs of the snapshot memory (the authors' 40,000)", min=1, max=MAX_KC
    )
    compass_eta: float = config_field(
        0.015, "rotational compass: the snapshot memory's learning rate (the authors' 0.015)", min=0.0
    )
    compass_kc_threshold: float = config_field(0.04, "rotational compass: KC threshold (the authors' 0.04)", min=0.0)
    compass_signal: str = config_field(
        "normalised",
        "rotational compass: minimise 'normalised' (r_mbon per firing KC) or 'novelty' (r_mbon)",
        choices=("normalised", "novelty"),
    )
    compass_scan_deg: float = config_field(
        15.0, "rotational compass: scanned headings every this many degrees", min=0.0, min_exclusive=True
    )
    temporal_gain: float = config_field(0.1, "temporal compass: 45-deg TB1 shifts per unit rise of r_mbon", min=0.0)
    initial_heading_m: float = config_field(
        0.3, "initial heading: the direction of travel after this much path", min=0.0, min_exclusive=True
    )
    search: str = config_field(
        "off",
        "a systematic search near the expected goal (neuroant.sim.search): 'off' (the spec's "
        "test) or 'spiral' (once held in place, an outward spiral about that place)",
        choices=("off", "spiral"),
    )
    search_spacing_m: float = config_field(
        0.0, "search: the spiral's loop spacing; 0 = twice success_radius_m (loops leave no gap)", min=0.0
    )
