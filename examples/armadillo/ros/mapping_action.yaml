# Skill mapping of the ARMadillo example with navigation as an actionlib action server
# (/armadillo/navigate, type armadillo_skills/Navigate from action/Navigate.action): the goal
# carries the arguments, the robot publishes its progress as feedback, and a goal still running
# at its deadline (or cancelled by the planner) is preempted. The other skills are the services
# of mapping.yaml. Serve it with
#   robot_node.py --mapping examples/armadillo/ros/mapping_action.yaml --time-scale 0.05
version: 1
model: environment_armadillo
defaults: {timeout: 60, wait: 5}
action_files:
  armadillo_skills/Navigate: action/Navigate.action
srv:
  armadillo_skills/sense_object: srv/sense_object.srv
  armadillo_skills/pick_unknown: srv/pick_unknown.srv
  armadillo_skills/place_unknown: srv/place_unknown.srv
  armadillo_skills/push_button: srv/push_button.srv
objects:
  robot: [armadillo]
  obj: [can, table1, table2, table3, table4]
  discrete_location: [lab211, outside_lab211, auditorium, corridor, near_elevator1, elevator1,
                      open_area, corner_area]
  outer_elv_button: [up, down]
actions:
  robot_navigation:
    params: {robot: robot, location1: discrete_location, location2: discrete_location}
    action_server: /armadillo/navigate
    type: armadillo_skills/Navigate
    request: {robot: "{robot}", location: "{location1}", destination: "{location2}"}
    response: {field: result, values: {success: success, failure: failure, invalid: invalid}}
    feedback: progress
    timeout: 40          # 2 x the PLP's runtime (uniform 20..20 s); the goal is preempted then
    monitor:             # a goal still running past its PLP runtime's 0.99 quantile (20 s,
      runtime_limit: 20  # + 25 %) is preempted and reported as the PLP's failure
      on_overrun: failure
  sense_object:
    params: {robot: robot, obj: obj, location: discrete_location}
    service: /armadillo/sense_object
    type: armadillo_skills/sense_object
    request: {robot: "{robot}", obj: "{obj}", discrete_location: "{location}"}
    response:
      field: result
      values: {failed: failure, not_seen: observed_false, seen: observed_true, invalid: invalid}
    timeout: 40          # 2 x max(normal 8 s + 3 sd, uniform 0..20 s)
    on_interrupt: retry  # sensing has no effects: running it again is safe
  pick_unknown:
    params: {robot: robot, obj: obj, location: discrete_location}
    service: /armadillo/pick_unknown
    type: armadillo_skills/pick_unknown
    request: {robot: "{robot}", obj: "{obj}", discrete_location: "{location}"}
    response: {field: result, values: {success: success, failure: failure, invalid: invalid}}
    timeout: 14
  place_unknown:
    params: {robot: robot, obj1: obj, obj2: obj, location: discrete_location}
    service: /armadillo/place_unknown
    type: armadillo_skills/place_unknown
    request: {robot: "{robot}", obj: "{obj1}", obj_on: "{obj2}", discrete_location: "{location}"}
    response: {field: result, values: {success: success, failure: failure, invalid: invalid}}
    timeout: 20
  push_button:
    params: {robot: robot, near_elevator: discrete_location, button: outer_elv_button}
    service: /armadillo/push_button
    type: armadillo_skills/push_button
    request: {robot: "{robot}", near_elevator: "{near_elevator}", button: "{button}"}
    response: {field: result, values: {success: success, failure: failure, invalid: invalid}}
    timeout: 16
