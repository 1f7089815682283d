<?xml version="1.0" encoding="UTF-8"?>
<!-- Station line_ur5 (see line_ur5.toml): parts from the SCARA's unloading section, inside the
     collision-zone handshake, to the mobile robot. Runs in the line: cell run line with sim. -->
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="shift">
      <SetDigitalOutput name="no part placed (yet)" signal="digital_out1" value="false"/>
      <MoveHome name="to ready" joints="ready"/>
      <KeepRunningUntilFailure>
        <SubTree ID="Cycle" name="cycle" _autoremap="true"/>
      </KeepRunningUntilFailure>
    </Sequence>
  </BehaviorTree>

  <BehaviorTree ID="Cycle">
    <!-- One job per cycle, chosen by its conditions; a job that fails fails the cycle (and the shift):
         a zone fault or a lost part must stop the station, not be skipped. -->
    <IfThenElse name="next job">
      <Sequence name="AMR waiting, parts in storage?">
        <DigitalInputIs name="AMR ready?" signal="digital_in2"/>
        <DigitalInputIs name="parts in storage?" signal="digital_in5"/>
      </Sequence>
      <Sequence name="storage to the AMR">
        <Pick name="take from storage" pose="storage" approach_mm="50"/>
        <SubTree ID="HandOff" name="hand off from storage"/>
      </Sequence>
      <IfThenElse name="from the SCARA?">
        <Sequence name="a part in the unloading section, and room for it?">
          <DigitalInputIs name="part in the unloading section?" signal="digital_in1"/>
          <Fallback name="somewhere to put it?">
            <DigitalInputIs name="AMR ready" signal="digital_in2"/>
            <Sequence name="room in storage">
              <ScriptCondition name="holding parts?" code="amr_policy == 'hold'"/>
              <DigitalInputIs name="storage not full" signal="digital_in6" level="false"/>
            </Sequence>
            <ScriptCondition name="or wait for the AMR" code="amr_policy == 'wait'"/>
          </Fallback>
        </Sequence>
        <Sequence name="from the SCARA">
          <InZone name="in the SCARA's zone" zone="pick">
            <Sequence name="visit">
              <Pick name="pick from the unloading section" pose="slot" approach_mm="80"/>
              <MoveTo name="out of the zone" pose="pick_clear"/>
            </Sequence>
          </InZone>
          <IfThenElse name="put it">
            <DigitalInputIs name="AMR ready" signal="digital_in2"/>
            <SubTree ID="HandOff" name="hand off"/>
            <IfThenElse name="the AMR is away">
              <Sequence name="hold it?">
                <ScriptCondition name="holding parts?" code="amr_policy == 'hold'"/>
                <DigitalInputIs name="storage not full" signal="digital_in6" level="false"/>
              </Sequence>
              <Place name="into storage" pose="storage" approach_mm="50"/>
              <Sequence name="wait for the AMR">
                <WaitForDigitalInput name="AMR ready" signal="digital_in2" timeout_ms="{amr_wait_ms}"/>
                <SubTree ID="HandOff" name="hand off when it comes"/>
              </Sequence>
            </IfThenElse>
          </IfThenElse>
        </Sequence>
        <Sleep name="nothing to do" msec="100"/>
      </IfThenElse>
    </IfThenElse>
  </BehaviorTree>

  <BehaviorTree ID="HandOff">
    <Sequence name="to the AMR">
      <Place name="onto the AMR's deck" pose="amr_deck" approach_mm="50"/>
      <SetDigitalOutput name="part placed" signal="digital_out1" value="true"/>
      <WaitForDigitalInput name="the AMR took it" signal="digital_in2" level="false" timeout_ms="10000"/>
      <SetDigitalOutput name="placed: back to 0" signal="digital_out1" value="false"/>
    </Sequence>
  </BehaviorTree>
</root>
