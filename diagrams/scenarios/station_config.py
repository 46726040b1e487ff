"""Where the world is, for an arm scenario: ``station:``. ``simulated`` (the default): the world
and the controller in one diagram. ``lcm``: Drake's LCM between them, as between a controller
and a real arm (``diagrams.scenarios.station`` builds the simulated station's side,
``diagrams.scenarios.lcm_controller`` the controller's)."""

from dataclasses import dataclass

from pydrake.lcm import DrakeLcm

from diagrams.systems.lcm_arm import DEFAULT_CHANNELS, PROTOCOLS
from diagrams.systems.lcm_camera import image_channel
from ibvs.validation import FieldError, require_choice, require_positive

STATION_KINDS = ("simulated", "lcm")
# Drake's own default URL: multicast that never leaves the host (ttl=0).
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


@dataclass
class StationConfig:
    """Where the world is. ``kind``: ``simulated`` (in this diagram) or ``lcm`` (across LCM
    at ``lcm_url``; ``memq://`` runs the station in this process, stepped beside the
    controller). ``protocol``: the arm's messages, ``iiwa`` (lcmt_iiwa_*) or ``panda``
    (lcmt_panda_*, position mode); the channels (empty: the protocol's, IIWA_STATUS /
    IIWA_COMMAND or PANDA_STATUS / PANDA_COMMAND) and ``camera_name`` (images on
    DRAKE_RGBD_CAMERA_IMAGES_<camera_name>). ``status_period``: the station's status and the
    controller's commands, every this many seconds (iiwa 0.005, Panda 0.001). The controller
    waits ``start_timeout_s`` for a first status; a run whose status or images are older than
    ``status_timeout_s`` / ``image_timeout_s`` ends ``station_lost``. ``log_file``: an LCM log
    the controller writes of every message it hears and sends, with its scenario (empty:
    none; ``ibvs-sim replay`` turns it into a run folder)."""

    kind: str = "simulated"
    lcm_url: str = DEFAULT_LCM_URL
    protocol: str = "iiwa"
    status_channel: str = ""
    command_channel: str = ""
    camera_name: str = "camera"
    status_period: float = 0.005
    start_timeout_s: float = 10.0
    status_timeout_s: float = 0.25
    image_timeout_s: float = 0.5
    log_file: str = ""

    def check(self, camera_period: float) -> None:
        require_choice("station.kind", self.kind, STATION_KINDS)
        require_choice("station.protocol", self.protocol, PROTOCOLS)
        for name in ("status_period", "start_timeout_s", "status_timeout_s",
                     "image_timeout_s"):
            require_positive(f"station.{name}", getattr(self, name))
        if not self.lcm_url.split("://")[0] in ("udpm", "memq", "tcpq", "file"):
            raise FieldError("station.lcm_url", f"must be an LCM URL: udpm://, memq://, "
                             f"tcpq:// or file:// (got {self.lcm_url!r})")
        if self.status_timeout_s < 2 * self.status_period:
            raise FieldError("station.status_timeout_s", f"must be at least two status "
                             f"periods ({2 * self.status_period:g} s; got "
                             f"{self.status_timeout_s:g})")
        if self.image_timeout_s < 2 * camera_period:
            raise FieldError("station.image_timeout_s", f"must be at least two camera "
                             f"frames ({2 * camera_period:g} s, controller.period; got "
                             f"{self.image_timeout_s:g})")

    @property
    def channels(self) -> tuple[str, str, str]:
        """(status, command, images) channels."""
        status, command = DEFAULT_CHANNELS[self.protocol]
        return (self.status_channel or status, self.command_channel or command,
                image_channel(self.camera_name))

    @property
    def in_process(self) -> bool:
        """The bus is this process's own (memq://): the station runs here."""
        return self.lcm_url.startswith("memq://")


def lcm_bus(url: str) -> DrakeLcm:
    """Drake's LCM at ``url``; a URL LCM cannot open is a FieldError naming
    ``station.lcm_url``."""
    try:
        return DrakeLcm(url)
    except RuntimeError as error:
        raise FieldError("station.lcm_url", f"LCM cannot open {url}: "
                         f"{' '.join(str(error).split())}") from None
