"""``features: lines``: the lines through the polygon's sides (ibvs.lines)."""

from diagrams.scenarios.families.polygon import PolygonFamily
from ibvs.lines import LineLaw


class Lines(PolygonFamily):
    name = "lines"

    def make_law(self, scenario, settings, s_desired, Z_desired, points, camera, believed,
                 texture):
        return LineLaw(settings, s_desired, Z_desired)


LINES = Lines()
