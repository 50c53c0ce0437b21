# Skill mapping used by the fault tests: every action calls a service served by the test process.
version: 1
model: faults
defaults: {timeout: 5, wait: 1}
objects:
  thing: [apple, pear]
srv:
  rospomdp_test/Skill: Skill.srv
actions:
  ok:
    params: {x: thing}
    service: /t/ok
    type: rospomdp_test/Skill
    request: {a: "{x}", b: const}
    response: {field: result, values: {success: success, failure: failure}}
  named:                       # service name built from the argument, like the original navigation
    params: {x: thing}
    service: "/t/named_{x}"
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result, values: {success: success, failure: failure}}
  missing:
    params: {x: thing}
    service: /t/nobody_serves_this
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result}
  missing_as_failure:
    params: {x: thing}
    service: /t/nobody_serves_this
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result}
    on_unavailable: failure
  raises:
    params: {x: thing}
    service: /t/raise
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result}
  raises_as_failure:
    params: {x: thing}
    service: /t/raise
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result}
    on_error: failure
  hangs:
    params: {x: thing}
    service: /t/hang
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result}
    timeout: 1
  echo:                          # identity mapping: the response string is the symbol
    params: {x: thing}
    service: /t/echo
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result}
  strict:                        # values listed: anything else is refused by the dispatcher
    params: {x: thing}
    service: /t/echo
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result, values: {success: success}}
  slow:                          # takes 1.5 s, counts its calls
    params: {x: thing}
    service: /t/slow
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result, values: {success: success}}
  slow_retry:
    params: {x: thing}
    service: /t/slow
    type: rospomdp_test/Skill
    request: {a: "{x}"}
    response: {field: result, values: {success: success}}
    on_interrupt: retry
  trigger:                       # a std_srvs type: boolean response
    params: {}
    service: /t/trigger
    type: std_srvs/Trigger
    response: {field: success, values: {true: success, false: failure}}
  empty:                         # std_srvs/Empty: nothing to read, a constant symbol
    params: {}
    service: /t/empty
    type: std_srvs/Empty
    response: {constant: success}
  setbool:                       # a constant request field
    params: {}
    service: /t/setbool
    type: std_srvs/SetBool
    request: {data: true}
    response: {field: success, values: {true: success, false: failure}}
