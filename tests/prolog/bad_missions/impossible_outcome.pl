mission(impossible_outcome, []).
initial(a).
phase(a, dive(0.4), [],
      [reached -> success, fault -> failure,
       target_lost -> failure, timeout -> failure]).
