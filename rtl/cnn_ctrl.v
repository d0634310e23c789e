// cnn_ctrl -- the step controller: INIT, then per step HOST_IN -> HALO -> COMPUTE -> BARRIER.
//
// docs/microarch.md "Step phases". A phase of zero length is skipped (no host words, one PE,
// no barrier). HOST_IN ends in the cycle the bus accepts the last word; HALO lasts
// ceil(2 M L / HW) cycles; COMPUTE ends in the cycle every PE has written back its last cell
// (max_k compute_k + D - 1 cycles, produced by the PE pipelines); BARRIER lasts B cycles and the
// state banks swap as the step ends. `cycles` is the length of the last step, counted here.
`default_nettype none

module cnn_ctrl (
    clk,
    rst,
    init_done,
    step_req,
    nwords,
    bus_last,
    comp_done,
    ready,
    busy,
    enter_host,
    in_host,
    in_halo,
    halo_base,
    enter_comp,
    in_comp,
    bank,
    cycles,
    step_no
);
    parameter integer ROWS = 4;
    parameter integer L = 2;
    parameter integer P = 2;
    parameter integer HW = 1;           // halo words per cycle per link
    parameter integer B = 4;            // barrier cycles

    `include "cnn_fixed.vh"

    localparam [2:0] S_INIT = 3'd0, S_IDLE = 3'd1, S_HOST = 3'd2, S_HALO = 3'd3, S_COMP = 3'd4,
                     S_BAR = 3'd5;
    localparam integer HALO_WORDS = 2 * ROWS * L;

    input wire clk;
    input wire rst;
    input wire init_done;
    input wire step_req;                // start a step (sampled in IDLE)
    input wire [31:0] nwords;           // host words of this step (0: no HOST_IN)
    input wire bus_last;
    input wire comp_done;               // every PE has finished its last write-back
    output wire ready;
    output wire busy;
    output wire enter_host;
    output wire in_host;
    output wire in_halo;
    output wire [31:0] halo_base;
    output wire enter_comp;
    output wire in_comp;
    output reg bank;
    output reg [31:0] cycles;
    output reg [31:0] step_no;          // steps finished since reset (the dither's step index)

    reg [2:0] state;
    reg [2:0] nxt;
    reg [31:0] hcnt;
    reg [31:0] bcnt;
    reg [31:0] ccnt;

    wire halo_last = cnn_cmul(hcnt + 32'd1, HW) >= HALO_WORDS;
    wire bar_last = (bcnt + 32'd1 == B);
    wire [2:0] after_host = (P > 1) ? S_HALO : S_COMP;
    wire [2:0] after_comp = (B > 0) ? S_BAR : S_IDLE;

    always @* begin
        nxt = state;
        case (state)
            S_INIT: if (init_done) nxt = S_IDLE;
            S_IDLE: if (step_req) nxt = (nwords != 32'd0) ? S_HOST : after_host;
            S_HOST: if (bus_last) nxt = after_host;
            S_HALO: if (halo_last) nxt = S_COMP;
            S_COMP: if (comp_done) nxt = after_comp;
            S_BAR:  if (bar_last) nxt = S_IDLE;
            default: nxt = S_INIT;
        endcase
    end

    assign ready = (state == S_IDLE);
    assign busy = (state != S_IDLE) && (state != S_INIT);
    assign enter_host = (state != S_HOST) && (nxt == S_HOST);
    assign in_host = (state == S_HOST);
    assign in_halo = (state == S_HALO);
    assign halo_base = cnn_cmul(hcnt, HW);
    assign enter_comp = (state != S_COMP) && (nxt == S_COMP);
    assign in_comp = (state == S_COMP);
    wire step_end = busy && (nxt == S_IDLE);

    always @(posedge clk) begin
        if (rst) begin
            state <= S_INIT;
            hcnt <= 32'd0;
            bcnt <= 32'd0;
            ccnt <= 32'd0;
            bank <= 1'b0;
            cycles <= 32'd0;
            step_no <= 32'd0;
        end else begin
            state <= nxt;
            hcnt <= (state == S_HALO) ? hcnt + 32'd1 : 32'd0;
            bcnt <= (state == S_BAR) ? bcnt + 32'd1 : 32'd0;
            if (busy)
                ccnt <= ccnt + 32'd1;
            if (step_end) begin
                cycles <= ccnt + 32'd1;
                ccnt <= 32'd0;
                bank <= ~bank;
                step_no <= step_no + 32'd1;
            end
        end
    end
endmodule

`default_nettype wire
