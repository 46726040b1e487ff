"""What every feature family answers (`Family`), with the answers most families share."""

from cameras.targets import add_target_board
from ibvs.ibvs_law import MIN_POINTS
from ibvs.validation import FieldError

RENDERED_TOLERANCE_PX = 0.5


class Family:
    """A feature family: ``name`` (the value of ``features:``), what it supports
    (``batch_covered``: the batch engine runs it; ``point_task``: an error of point
    coordinates, which feed-forward and the lag theory need; ``over_lcm``: a controller
    over LCM runs it; ``image_task``: its error is the image's own, in grey levels, so that
    the points are only its corners, recorded wherever they are; ``polygon_target``: its
    board is the filled polygon of the points, not their dots), and the hooks below."""

    name = ""
    batch_covered = False
    point_task = False
    over_lcm = True
    image_task = False
    polygon_target = False

    def check(self, scenario) -> None:
        """The family's needs of the scenario's other settings (FieldErrors)."""
        for name, value, needed in (("controller.law", scenario.controller.law, "ibvs"),
                                    ("target", scenario.target, "dots")):
            if value != needed:
                raise FieldError("features", f"{self.name} needs {name} {needed} (got "
                                 f"{value})")

    def texture(self, scenario):
        """What the family prints on the target (None: nothing)."""
        return None

    def make_law(self, scenario, settings, s_desired, Z_desired, points, camera, believed,
                 texture):
        """The law that servos s to s* (``s_desired``) at depths Z* (``Z_desired``)."""
        raise NotImplementedError

    def tolerances(self, scenario, law, tolerance: float, tolerance_px: float
                   ) -> tuple[float, float]:
        """The stopping rule's (tolerance, tolerance_px): on the rendered camera, 0.5 px
        unless given."""
        if tolerance_px == 0 and scenario.camera.kind == "rendered":
            tolerance_px = RENDERED_TOLERANCE_PX
        return tolerance, tolerance_px

    def on_task_error(self, tolerance_px: float) -> bool:
        """Whether the run stops on the task's own error (else on the points' image error)."""
        return tolerance_px == 0

    def judged(self, seen: int, recorded: bool) -> bool:
        """Whether the final error is measured, ``seen`` points seen in the last record."""
        return seen >= MIN_POINTS

    def add_target(self, plant, resolved, X_PT, parent) -> None:
        """The rendered target at X_PT (on the plant frame ``parent``): the points' dots, or
        their filled polygon."""
        scenario = resolved.scenario
        add_target_board(plant, scenario.target_board, resolved.target_points, X_PT,
                         resolved.board_frame, parent=parent, polygon=self.polygon_target)

    def extractor(self, resolved, camera):
        """The extractor of what the family servos on in ``camera``'s images."""
        raise NotImplementedError

    def image_source(self, builder, resolved, X_WC_port, p_WP, rendered):
        """(the system whose features, depths and visible outputs the controller reads, the
        extractor or None) when the family measures in its own way; None: the measurement
        chain of points (extractor, depth, latency, pose)."""
        return None
