<?xml version="1.0" encoding="UTF-8"?>
<!-- The test SCARA: unload a part into the shared zone (the reactive guard `pause` halts the visit),
     wait, retreat. Stopping: out of the zone, give it back. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <KeepRunningUntilFailure>
      <Sequence name="unload one">
        <Fallback name="a part in hand">
          <PartHeld name="holding one?"/>
          <Sequence name="take one">
            <WaitForDigitalInput name="part at the source" signal="in4"/>
            <Pick name="pick" pose="source" approach_mm="30"/>
            <MoveTo name="back out" pose="clear"/>
          </Sequence>
        </Fallback>
        <WaitForDigitalInput name="slot empty" signal="in5" level="false"/>
        <ReactiveSequence name="unless paused">
          <ScriptCondition name="not paused" code="!pause"/>
          <InZone name="in the zone" zone="pick">
            <Sequence name="unload">
              <Place name="put it down" pose="slot" approach_mm="30"/>
              <Sleep name="wait" msec="{dwell_ms}"/>
              <MoveTo name="retreat" pose="clear"/>
            </Sequence>
          </InZone>
        </ReactiveSequence>
      </Sequence>
    </KeepRunningUntilFailure>
  </BehaviorTree>

  <BehaviorTree ID="Stopping">
    <Sequence name="stopping">
      <!-- A Place halted after "vacuum off" leaves the part falling: let it land before the arm moves. -->
      <Sleep name="let the gripper settle" msec="150"/>
      <MoveTo name="out of the zone" pose="clear"/>
      <ReleaseZone name="give the zone back" zone="pick"/>
    </Sequence>
  </BehaviorTree>
</root>
