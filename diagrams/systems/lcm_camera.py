"""A camera's color (and depth) images over Drake's LCM, as ``CameraConfig`` publishes them:
an ``lcmt_image_array`` on ``DRAKE_RGBD_CAMERA_IMAGES_<camera>``, zlib-compressed (lossless)
by default."""

from __future__ import annotations

from typing import NamedTuple

from drake import lcmt_image_array
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.sensors import ImageToLcmImageArrayT, LcmImageArrayToImages, PixelType

from diagrams.systems.lcm_arm import MessageStamp


def image_channel(camera_name: str) -> str:
    """The channel ``CameraConfig`` publishes ``camera_name``'s images on."""
    return f"DRAKE_RGBD_CAMERA_IMAGES_{camera_name}"


class ImageReceiver(NamedTuple):
    """``color_image``, ``depth_image``: the last message's ``ImageRgba8U`` and
    ``ImageDepth32F`` (empty until one arrives; the depth, when the camera sends one);
    ``utime`` (1), ``received`` (1): that message's `MessageStamp` (its header's utime, the
    sender's time of the image in microseconds)."""

    color_image: OutputPort
    depth_image: OutputPort
    utime: OutputPort
    received: OutputPort


def add_image_publisher(builder: DiagramBuilder, lcm, camera_name: str,
                        color_image_port: OutputPort, period: float,
                        depth_image_port: OutputPort | None = None,
                        compress: bool = True) -> LcmPublisherSystem:
    """Adds to ``builder`` the publishing of ``color_image_port`` (an ``ImageRgba8U``) and
    ``depth_image_port`` (an ``ImageDepth32F``, when given) every ``period`` s on ``lcm`` (a
    ``DrakeLcm`` or an ``LcmInterfaceSystem``), on `image_channel` (``camera_name``); the
    images' frame names are ``rgb`` and ``depth``. Returns the publisher."""
    to_message = builder.AddSystem(ImageToLcmImageArrayT(do_compress=compress))
    to_message.set_name(f"image_to_lcm_{camera_name}")
    builder.Connect(color_image_port,
                    to_message.DeclareImageInputPort[PixelType.kRgba8U]("rgb"))
    if depth_image_port is not None:
        builder.Connect(depth_image_port,
                        to_message.DeclareImageInputPort[PixelType.kDepth32F]("depth"))
    publisher = builder.AddSystem(LcmPublisherSystem.Make(
        image_channel(camera_name), lcmt_image_array, lcm, publish_period=period,
        use_cpp_serializer=True))
    builder.Connect(to_message.image_array_t_msg_output_port(), publisher.get_input_port())
    return publisher


def add_image_receiver(builder: DiagramBuilder, lcm, camera_name: str) -> ImageReceiver:
    """Adds to ``builder`` the reception of ``camera_name``'s images on ``lcm`` (a
    ``DrakeLcm`` or an ``LcmInterfaceSystem``), from `image_channel` (``camera_name``)."""
    channel = image_channel(camera_name)
    subscriber = builder.AddSystem(LcmSubscriberSystem.Make(
        channel, lcmt_image_array, lcm, use_cpp_serializer=True))
    to_images = builder.AddSystem(LcmImageArrayToImages())
    to_images.set_name(f"lcm_to_images_{camera_name}")
    builder.Connect(subscriber.get_output_port(), to_images.image_array_t_input_port())
    stamp_subscriber = LcmSubscriberSystem.Make(channel, lcmt_image_array, lcm)
    stamp_subscriber.set_name(f"{channel}_stamp_subscriber")
    builder.AddSystem(stamp_subscriber)
    stamp = builder.AddSystem(MessageStamp(
        lcmt_image_array, utime=lambda message: message.header.utime,
        size=lambda message: message.num_images))
    builder.Connect(stamp_subscriber.get_output_port(), stamp.GetInputPort("message"))
    return ImageReceiver(to_images.color_image_output_port(),
                         to_images.depth_image_output_port(), stamp.GetOutputPort("utime"),
                         stamp.GetOutputPort("received"))
