"""The MeTTA ids declared as data (read by the registry without importing torch or :mod:`.method`)."""

from svrbench.methods.base import MethodSpec

VERSION = "6"  # bump when the code computes a reconstruction differently (3: antialiasing crossings keep their
# edge ends; the export is placed at the view camera's distance; 4: the views prior's bank defaults to the 32 source
# views; 5: the normalised frame is scaled to fit the views' visual hull, `grid.hull_bound`; 6: the lattice
# silhouette term grows and fills only points every view sees); a built method's version is VERSION+<digest of its
# resolved hyper-parameter set and init> (method.settings_version), so cached runs recompute

_OPTIONS = {"preset": "hyper-parameter set: cpu | official | a TOML path",
            "init": "stage-1 init kind or a registered method id",
            "init_options": "table for the init", "prior_options": "table for the prior",
            "overrides": "{'section.key': value} over the hyper-parameter set", "iterations": "optimisation steps",
            "tet_res": "tet grid resolution", "render_res": "render resolution (pixels)",
            "time_budget_s": "stop after this many seconds", "device": "auto | cpu | cuda",
            "export_obj": "also write OBJ/MTL", "threads": "torch CPU threads"}


def _variant(id: str, attr: str, description: str, stand_in: bool = False, gt: bool = False) -> MethodSpec:
    return MethodSpec(id=id, target=f"svrbench.methods.metta.method:{attr}", kind="published", stand_in=stand_in,
                      version=VERSION,
                      description=description, needs=("mask", "camera") + (("gt_mesh",) if gt else ()),
                      resources={"gpu": 0, "ram_gb": 4}, options=_OPTIONS)


SPECS = (
    _variant("metta", "metta", "MeTTA test-time adaptation with the Zero123-XL SDS prior (checkpoint from a user path)"),
    _variant("metta-views-oracle", "metta_views_oracle",
             "MeTTA with GT renders at the novel poses as the prior (oracle stand-in)", stand_in=True, gt=True),
    _variant("metta-views-degraded", "metta_views_degraded",
             "MeTTA with degraded GT renders as the prior (stand-in for a diffusion model)", stand_in=True, gt=True),
    _variant("metta-noprior", "metta_noprior", "MeTTA with reference-view losses and regularisers only (no prior)"),
    MethodSpec(id="metta-official", target="svrbench.methods.metta.official:MettaOfficialMethod", kind="published",
               description="the official MeTTA main.py as an external command (checkpoints checked first)",
               version="official-695db91", needs=("mask", "camera"), resources={"gpu": 1, "ram_gb": 48},
               options={"repo": "checkout of postech-ami/MeTTA (required)", "python": "its interpreter",
                        "ckpt": "Zero123-XL checkpoint", "zero123_config": "Zero123 config YAML",
                        "extra_args": "list of extra arguments", "timeout_s": "seconds before it is killed"}),
)
