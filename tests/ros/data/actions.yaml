# Skill mapping of the action tests: actionlib servers served by the test process.
version: 1
model: actions
defaults: {timeout: 5, wait: 2}
objects:
  thing: [apple, pear]
action_files:
  rospomdp_acttest/Move: Move.action
actions:
  move:
    params: {x: thing}
    action_server: /t/move
    type: rospomdp_acttest/Move
    request: {target: "{x}", seconds: 0.5}
    response: {field: result, values: {success: success, failure: failure}}
    feedback: progress
  move_long:                   # 30 s of work against a 1 s deadline
    params: {x: thing}
    action_server: /t/move
    type: rospomdp_acttest/Move
    request: {target: "{x}", seconds: 30.0}
    response: {field: result, values: {success: success, failure: failure}}
    timeout: 1
  move_long_as_failure:
    params: {x: thing}
    action_server: /t/move
    type: rospomdp_acttest/Move
    request: {target: "{x}", seconds: 30.0}
    response: {field: result, values: {success: success, failure: failure}}
    timeout: 1
    on_timeout: failure
  move_slow:                   # 30 s of work, 20 s deadline: the planner cancels it first
    params: {x: thing}
    action_server: /t/move
    type: rospomdp_acttest/Move
    request: {target: "{x}", seconds: 30.0}
    response: {field: result, values: {success: success, failure: failure}}
    timeout: 20
  absent:
    params: {x: thing}
    action_server: /t/nobody_serves_this
    type: rospomdp_acttest/Move
    request: {target: "{x}"}
    response: {field: result}
    wait: 0.5
