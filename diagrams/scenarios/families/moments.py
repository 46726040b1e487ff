"""``features: moments``: the polygon's image moments (ibvs.moments), with the two rotation
invariants ``moment_invariants`` names."""

from diagrams.scenarios.families.polygon import PolygonFamily
from ibvs.moments import MomentLaw


class Moments(PolygonFamily):
    name = "moments"

    def make_law(self, scenario, settings, s_desired, Z_desired, points, camera, believed,
                 texture):
        return MomentLaw(settings, s_desired, Z_desired, scenario.moment_invariants)


MOMENTS = Moments()
