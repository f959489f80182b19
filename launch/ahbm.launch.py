"""
Launch the ahbm_ros node graph: ``ros2 launch ahbm_ros ahbm.launch.py scenario:=NAME``.

Arguments: scenario (name under config/scenarios or a YAML path), mode (lockstep or
live), controller (postural_controller or passive_controller), out_dir (run folder the
plant writes; empty: none) and params_file (ROS parameters of the nodes; default the
package's config/graph_params.yaml, which lists them).  The launch ends when the plant
has finished.  Without ros2 launch, ``ahbm launch`` starts the same graph.
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = (
    ('scenario', 'aeb_driver_standard', 'scenario name (config/scenarios) or YAML path'),
    ('mode', 'lockstep', 'lockstep (the plant waits for each control) or live (paced to '
                         'the wall clock)'),
    ('controller', 'postural_controller', 'postural_controller or passive_controller'),
    ('out_dir', '', 'run folder the plant writes on finish or shutdown (empty: none)'),
    ('params_file', PathJoinSubstitution([FindPackageShare('ahbm_ros'), 'config',
                                          'graph_params.yaml']),
     'ROS parameters of the nodes (--params-file)'),
)


def generate_launch_description():
    """Return the four nodes with the shared scenario and mode parameters."""
    common = {'scenario': LaunchConfiguration('scenario'), 'mode': LaunchConfiguration('mode')}
    params_file = LaunchConfiguration('params_file')

    def node(executable, **extra):
        return Node(package='ahbm_ros', executable=executable, output='screen',
                    parameters=[params_file, common, extra])

    plant = node('occupant_plant', out_dir=LaunchConfiguration('out_dir'))
    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=default, description=text)
          for name, default, text in ARGUMENTS],
        node('vehicle_source'), node('joint_sensor'), node(LaunchConfiguration('controller')),
        plant,
        RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=[
            EmitEvent(event=Shutdown(reason='occupant_plant finished'))])),
    ])
