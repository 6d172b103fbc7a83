"""Configuration shared by every task: sensors, control rate and action scaling."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field


@dataclass(frozen=True)
class EnvConfig:
    """Settings of a visuotactile task. Every field has a default; presets change a few."""

    image_size: int = 64
    """Side (px) of the square external camera image ``rgb``; e.g. 64, 128, 224."""
    tactile_shape: tuple[int, int] = (48, 36)
    """(rows, cols) of each tactile image, indentation map and shear field: rows along the finger
    (18.6 mm, row 0 at the tip), cols across it (14.3 mm), as a GelSight Mini's active area."""
    control_hz: float = 20.0
    """Control steps per simulated second (10-20 Hz)."""
    physics_dt: float = 0.002
    """Physics time step (s); at most 2 ms. ``n_substeps = 1 / (control_hz * physics_dt)``."""
    max_translation: float = 0.01
    """End-effector translation (m) per control step at |action| = 1 (0.2 m/s at 20 Hz)."""
    max_rotation: float = 0.1
    """End-effector rotation (rad, axis-angle in the world frame) per control step at |action| = 1."""
    tactile_noise_std: float = 3.0
    """Pixel noise (0-255 scale) of the tactile RGB images; ManiSkill-ViTac uses about 4. 0 = none."""
    tactile_ray_pitch_mm: float = 0.8
    """Spacing (mm) of the tactile rays on the gel, upsampled bilinearly to ``tactile_shape``: the gel
    cannot follow features much finer than its 4 mm thickness. 0 = one ray per pixel."""
    reward_type: str = "sparse"
    """"sparse": 1 on success, else 0. "dense": the task's documented shaping reward."""
    rgb: bool = True
    """Render the external camera (off only to measure the cost of physics and touch alone)."""
    tactile: bool = True
    """Compute the tactile maps and images (off only for benchmarks)."""
    extra: dict = field(default_factory=dict)
    """Task-specific overrides of the task's randomisation ranges (documented per task)."""

    def __post_init__(self):
        if self.physics_dt <= 0 or self.physics_dt > 0.002:
            raise ValueError(f"physics_dt must be in (0, 0.002] s, got {self.physics_dt}")
        ratio = 1.0 / (self.control_hz * self.physics_dt)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"1 / (control_hz * physics_dt) must be a whole number of physics steps; got "
                f"control_hz={self.control_hz}, physics_dt={self.physics_dt} -> {ratio:.4f}"
            )
        if not 10.0 <= self.control_hz <= 50.0:
            raise ValueError(f"control_hz must be in [10, 50], got {self.control_hz}")
        if self.image_size < 16:
            raise ValueError(f"image_size must be at least 16 px, got {self.image_size}")
        if len(self.tactile_shape) != 2 or min(self.tactile_shape) < 8:
            raise ValueError(f"tactile_shape must be (rows, cols), each >= 8, got {self.tactile_shape}")
        if self.reward_type not in ("sparse", "dense"):
            raise ValueError(f"reward_type must be 'sparse' or 'dense', got {self.reward_type!r}")
        if not self.tactile_ray_pitch_mm >= 0:
            raise ValueError(f"tactile_ray_pitch_mm must be >= 0 (0 = one ray per pixel), got {self.tactile_ray_pitch_mm}")
        if self.tactile_noise_std < 0:
            raise ValueError(f"tactile_noise_std must be >= 0, got {self.tactile_noise_std}")
        object.__setattr__(self, "tactile_shape", tuple(int(v) for v in self.tactile_shape))

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return round(1.0 / (self.control_hz * self.physics_dt))

    def to_dict(self) -> dict:
        return asdict(self)
