"""SIL as a plug-in controller for any vehicle of any SUMO study (``SILController``)."""
from sil_sumo.plugin.controller import (
                                        ARRIVED,
                                        COLLIDED,
                                        DRIVING,
                                        LEFT,
                                        TELEPORTED,
                                        ControlStep,
                                        SILController,
                                        VehicleNotFoundError,
)
from sil_sumo.plugin.params import LANE_CHANGE_MODE, SPEED_MODE, ControllerParams, PluginParams

__all__ = ["SILController", "ControlStep", "ControllerParams", "PluginParams",
           "VehicleNotFoundError", "SPEED_MODE", "LANE_CHANGE_MODE", "DRIVING", "ARRIVED",
           "COLLIDED", "TELEPORTED", "LEFT"]
