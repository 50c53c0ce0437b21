# Skill mapping of the patrol example (examples/patrol): navigation and guarding are actionlib
# action servers with the PLPs' runtime monitors, localization a service, and the intruder
# detector (a Detect PLP) a topic per room: a Detect call waits for a message on it saying
# "detected" (std_msgs/Bool true) and reads "not_detected" when none comes within its timeout.
# Serve it with the simulated rover (a true world of the model behind every skill):
#   python examples/patrol/ros/robot_node.py --time-scale 0.01
version: 1
model: environment_patrol
defaults: {timeout: 60, wait: 5}
action_files:
  patrol_skills/Navigate: action/Navigate.action
  patrol_skills/Guard: action/Guard.action
srv:
  patrol_skills/localize: srv/localize.srv
objects:
  robot: [rover]
  location: [dock, hall, lab]
actions:
  navigate:
    params: {robot: robot, from: location, to: location}
    action_server: /patrol/navigate
    type: patrol_skills/Navigate
    request: {robot: "{robot}", from_room: "{from}", to_room: "{to}"}
    response: {field: result, values: {success: success, failure: failure, invalid: invalid}}
    feedback: progress
    timeout: 40          # 2 x the PLP's runtime bound (uniform 10..20 s)
    monitor:
      runtime_limit: 19.9  # the 0.99 quantile of the PLP's runtime (uniform 10..20 s)
      on_overrun: failure  # stopped there: the PLP's failure
      # the PLP's progress measure (frequency 2: a period of 0.5 s), published by the rover
      progress: {topic: /patrol/navigate/progress, type: std_msgs/Float32, field: data, period: 0.5}
  localize:
    params: {robot: robot}
    service: /patrol/localize
    type: patrol_skills/localize
    request: {robot: "{robot}"}
    response: {field: result, values: {success: success, failure: failure, invalid: invalid}}
    timeout: 10
  detect_intruder:
    params: {robot: robot, room: location}
    topic: "/patrol/{robot}/detector/{room}"
    type: std_msgs/Bool
    condition: {field: data, equals: true}
    response: {constant: detected}
    on_timeout: not_detected  # no "detected" message within the timeout
    timeout: 1.5
  guard:
    params: {robot: robot, room: location}
    action_server: /patrol/guard
    type: patrol_skills/Guard
    request: {robot: "{robot}", room: "{room}"}
    response: {field: result, values: {success: success, failure: failure, invalid: invalid}}
    feedback: progress
    timeout: 240         # 2 x the PLP's runtime bound (120 s)
    monitor:
      runtime_limit: 120   # the 0.99 quantile of the PLP's runtimes (uniform 60..120 s, 120 s)
      on_overrun: failure
