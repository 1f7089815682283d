<?xml version="1.0" encoding="UTF-8"?>
<!-- Station {name}: a starter tree. Open it in Groot2, or edit it here. "cell validate" checks it and
     "cell run {name} with sim and parts 3" runs it on the simulated cell (see cell run help). -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <MoveHome name="go to ready" joints="ready"/>
      <KeepRunningUntilFailure>
        <SubTree ID="Cycle" name="cycle"/>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Cycle">
    <Sequence>
      <WaitForDigitalInput name="wait for a part" signal="digital_in0" level="true"/>
      <Pick name="pick the part" pose="pick" approach_mm="50"/>
      <Place name="put it down" pose="place" approach_mm="50"/>
      <MoveHome name="back to ready" joints="ready"/>
    </Sequence>
  </BehaviorTree>
</root>
