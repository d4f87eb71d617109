"""Write the synthetic demonstration that ``make demo`` retargets (assets/demos/).

Run: ``python scripts/make_bundled_demo.py``. The file is the noisy demo of
``tasks.synthetic.demos.noisy_synthetic_demo("mug_on_plate", 0)`` in the demo format v1.
"""

from __future__ import annotations

from demobridge_env.demo_io import save_demo
from demobridge_env.paths import assets_dir
from tasks.synthetic.demos import noisy_synthetic_demo

TASK, SEED = "mug_on_plate", 0


def main() -> None:
    demo, _ = noisy_synthetic_demo(TASK, SEED)
    path = assets_dir() / "demos" / f"{TASK}_synthetic_seed{SEED}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    save_demo(demo, path)
    print(f"wrote {path} ({demo.num_frames} frames, {demo.t[-1]:.1f} s)")


if __name__ == "__main__":
    main()
