"""``graspbench objects``, ``suites``, ``policies``, ``nets``, ``scene``: what graspbench holds, listed and shown."""

from __future__ import annotations

import json
import sys

from graspbench.errors import GraspbenchError


def _cmd_objects(args) -> int:
    from graspbench.objects.library import get_object_set, objects_table

    rows = objects_table(get_object_set(args.set, scale=args.scale, density_kg_m3=args.density, strict=args.strict))
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'name':<22} {'category':<8} {'size (m)':<22} {'mass (kg)':>9} {'parts':>5}")
    for r in rows:
        size = " x ".join(f"{s:.3f}" for s in r["size_m"])
        print(f"{r['name']:<22} {r['category']:<8} {size:<22} {r['mass_kg']:>9.3f} {r['n_parts']:>5}")
    print(f"{len(rows)} objects")
    return 0


def _cmd_suites(args) -> int:
    from graspbench.world.suite import available_suites, load_suite

    for name in available_suites():
        s = load_suite(name)
        print(f"{name:<16} {s.scene.arm:<5} {s.scene.camera_mount:<6} {s.mode:<8} {s.description}")
    return 0


def _cmd_policies(args) -> int:
    from graspbench.policies.registry import known_policies, policies_markdown, policy_class, policy_options

    if args.markdown:
        print(policies_markdown(), end="")
        return 0
    if args.learned:
        from graspbench.policies.registry import LEARNED

        print(" ".join(LEARNED))
        return 0

    for name in known_policies():
        try:
            opts = policy_options(policy_class(name))
            text = "any keyword" if opts is None else (", ".join(opts) or "none")
        except GraspbenchError as exc:
            text = f"(cannot load: {exc})"
        print(f"{name:<18} options: {text}")
    return 0


def _cmd_nets(args) -> int:
    from graspbench.learning.nets import nets_table  # raises TorchMissing (one line) without torch

    rows = nets_table(receptive_field=args.receptive_field)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    rf = args.receptive_field
    print(f"{'name':<16} {'parameters':>10} {'channels':<9} {'input':<9} {'paper':>10}  "
          + ("receptive field  " if rf else "") + "description")
    for r in rows:
        size = f"{r['input_size']}x{r['input_size']}"
        paper = f"{r['paper_parameters']:,}" if r["paper_parameters"] else "-"
        field = "-"
        if rf and r["receptive_field_px"]:  # as large as the input: at least that
            at_least = ">= " if r["receptive_field_px"] >= r["input_size"] else ""
            field = f"{at_least}{r['receptive_field_px']} px"
        print(f"{r['name']:<16} {r['parameters']:>10,} {r['channels']:<9} {size:<9} {paper:>10}  "
              + (f"{field:<15}  " if rf else "") + r["description"])
    return 0


def _cmd_scene(args) -> int:
    import numpy as np

    from graspbench.analysis.render import depth_to_colour, overview, save_png, side_by_side
    from graspbench.trial.run import first_observation
    from graspbench.world.suite import load_suite

    suite = load_suite(args.suite)
    world, obs = first_observation(suite.scene, args.seed)
    img = side_by_side([obs.rgb, depth_to_colour(obs.depth), overview(world.model, world.data)],
                       labels=[f"{suite.name} seed {args.seed}: RGB", "depth", "overview"])
    if args.out:
        save_png(args.out, img)
        print(f"wrote {args.out}", file=sys.stderr)
    if args.json:
        print(json.dumps({"suite": suite.name, "seed": args.seed, "arm": suite.scene.arm,
                          "camera": suite.scene.camera, "layout_tries": world.layout_tries,
                          "objects": world.object_poses(),
                          "depth_range_m": [float(obs.depth[obs.depth > 0].min()), float(obs.depth.max())] if np.any(obs.depth > 0) else None},
                         indent=2))
    return 0


def add_parsers(sub) -> None:
    """Add this module's commands to the ``graspbench`` subparsers ``sub``."""
    from graspbench.objects.library import DEFAULT_DENSITY_KG_M3

    s = sub.add_parser("objects", help="list the object library")
    s.add_argument("--json", action="store_true")
    s.add_argument("--set", default="builtin", help="'builtin', 'ycb' (75 YCB objects), 'procedural:N:SEED' (N seeded random objects) or a folder of OBJ/STL/PLY/GLB meshes")
    s.add_argument("--scale", type=float, default=1.0, help="metres per mesh unit of a folder (0.001 for mm)")
    s.add_argument("--density", type=float, default=DEFAULT_DENSITY_KG_M3, help="kg/m^3 for the masses of a folder's meshes")
    s.add_argument("--strict", action="store_true",
                   help="a folder's mesh file that cannot be an object is an error "
                        "(default: left out, with one warning)")
    s.set_defaults(func=_cmd_objects)


    s = sub.add_parser("suites", help="list the suite files in scenes/")
    s.set_defaults(func=_cmd_suites)


    s = sub.add_parser("policies", help="list the known policies (built-ins and installed plugins)")
    s.add_argument("--markdown", action="store_true",
                   help="the built-ins as docs/policies.md's Markdown table (what each reads, what it is, its options)")
    s.add_argument("--learned", action="store_true",
                   help="the learned built-ins' names on one line (the Makefile's gates run them)")
    s.set_defaults(func=_cmd_policies)


    s = sub.add_parser("nets", help="list the grasp networks (needs graspbench[learned])")
    s.add_argument("--json", action="store_true")
    s.add_argument("--receptive-field", action="store_true",
                   help="also the input square (px) one output pixel sees, measured by a backward pass")
    s.set_defaults(func=_cmd_nets)


    s = sub.add_parser("scene", help="build a scene and render its observation")
    s.add_argument("--suite", required=True)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", help="PNG: RGB | depth | overview")
    s.add_argument("--json", action="store_true", help="print the objects and their settled poses")
    s.set_defaults(func=_cmd_scene)

