// cnn_chip -- reference digital CNN array (docs/microarch.md): P PEs over column stripes, the
// step controller, the host bus, the template memories and the force memory.
//
// Host interface (all synchronous to clk):
//   ready        the chip is idle between steps (after initialisation)
//   step_req     start a step; nwords = host words of this step (forces, 0 for none)
//   host_words   the host's next LANES words {cell * L + layer, force word}; host_take of them
//                are accepted in a cycle (the modelled bus sets the pace)
//   busy         high for every cycle of a step; step_cycles = length of the last step
//   ld_*         write one (cell, layer) of the initial state into bank ld_b (when idle; load
//                both banks: fixed cells are never written back)
//   dbg_*        read one (cell, layer) of the current state (when idle): the word of the
//                address of one cycle is on dbg_u / dbg_w in the next (synchronous read)
//   events       saturation/wrap events of the last step
`default_nettype none

module cnn_chip (
    clk,
    rst,
    ready,
    step_req,
    nwords,
    host_words,
    host_take,
    busy,
    step_cycles,
    events,
    ld_en,
    ld_b,
    ld_r,
    ld_c,
    ld_p,
    ld_u,
    ld_w,
    dbg_r,
    dbg_c,
    dbg_p,
    dbg_u,
    dbg_w
);
    // array and micro-architecture
    parameter integer ROWS = 4;
    parameter integer COLS = 5;
    parameter integer L = 2;            // layers
    parameter integer P = 2;            // PEs (column stripes)
    parameter integer K = 3;            // multipliers per PE
    parameter integer W = 3;            // template words per cycle per PE
    parameter integer SV = 1;           // space-variant program (coefficients stream)
    parameter integer D = 7;            // pipeline depth (>= 5 + ceil(log2 K))
    parameter integer B = 4;            // barrier cycles
    parameter integer HW = 1;           // halo words per cycle
    parameter integer BUS_LAT = 0;      // host bus latency (cycles)
    parameter integer BUS_NUM = 1;      // host bus words per cycle = BUS_NUM / BUS_DEN
    parameter integer BUS_DEN = 1;
    // arithmetic (docs/fixed_point_model.md); mode codes of fixedpoint/modes.py
    parameter integer SB = 18;
    parameter integer SF = 14;
    parameter integer VB = 18;
    parameter integer VF = 22;
    parameter integer CB = 18;
    parameter integer CF = 16;
    parameter integer TK = 0;           // extra fractional bits of the tap and input words (block scaling)
    parameter integer EF = 0;           // error-feedback rounding (noise_shaping: error_feedback)
    parameter integer DITHER = 0;       // seeded dithered rounding (noise_shaping: dither)
    parameter integer SEED = 0;         // its seed
    parameter integer AB = 48;
    parameter integer KIND = 0;         // 0 symplectic_euler, 1 forward_euler, 2 chua_yang, 3 fsr
    parameter integer RMODE = 6;
    parameter integer OMODE = 0;
    parameter integer AMODE = 0;
    // program shape (from the export manifest)
    parameter integer BND_R = 0;        // 0 open, 1 wrap, 2 replicate
    parameter integer BND_C = 0;
    parameter integer TMAX = 14;
    parameter integer BIAS_LS = 1;
    parameter integer NBW = 6;
    parameter integer HAS_COEF = 1;
    parameter integer HAS_SELF = 1;
    parameter integer HAS_INPUT = 1;
    parameter integer HAS_BIAS = 0;
    parameter integer HAS_FIXED = 1;
    parameter integer HAS_NBR = 0;
    parameter BIAS_FILE = "bias.hex";
    parameter FIXED_FILE = "fixed.hex";
    parameter NBR_FILE = "nbr.hex";
    parameter NTAPS_FILE = "ntaps.hex";

    `include "cnn_fixed.vh"

    localparam integer N = ROWS * COLS;
    localparam integer G = (SV != 0 && W < K) ? W : K;
    localparam integer CWB = cnn_abits(N);
    localparam integer LWB = cnn_abits(L);
    localparam integer RWB = cnn_abits(ROWS);
    localparam integer CCW = cnn_abits(COLS);
    localparam integer FAW = cnn_abits(N * L);
    localparam integer LANES = (BUS_NUM + BUS_DEN - 1) / BUS_DEN;
    localparam integer HWW = FAW + SB;
    localparam integer NG = (TMAX + G - 1) / G;
    localparam integer TCL = (SV != 0 || HAS_INPUT != 0) ? 1 : 0;
    localparam integer TAW = cnn_abits(((TCL != 0) ? ROWS * ((COLS + P - 1) / P) : 1) * L * NG);

    input wire clk;
    input wire rst;
    output wire ready;
    input wire step_req;
    input wire [31:0] nwords;
    input wire [LANES*HWW-1:0] host_words;
    output wire [7:0] host_take;
    output wire busy;
    output wire [31:0] step_cycles;
    output wire [31:0] events;
    input wire ld_en;
    input wire ld_b;
    input wire [RWB-1:0] ld_r;
    input wire [CCW-1:0] ld_c;
    input wire [LWB-1:0] ld_p;
    input wire [SB-1:0] ld_u;
    input wire [VB-1:0] ld_w;
    input wire [RWB-1:0] dbg_r;
    input wire [CCW-1:0] dbg_c;
    input wire [LWB-1:0] dbg_p;
    output wire [SB-1:0] dbg_u;
    output wire [VB-1:0] dbg_w;

    // ------------------------------------------------------------------ controller and host bus
    wire init_done, bus_last, comp_done, enter_host, in_host, in_halo, enter_comp, in_comp, bank;
    wire [31:0] halo_base;
    wire [31:0] step_no;
    wire [P-1:0] pe_init, pe_done;
    assign init_done = &pe_init;
    assign comp_done = &pe_done;

    cnn_ctrl #(.ROWS(ROWS), .L(L), .P(P), .HW(HW), .B(B)) u_ctrl (
        .clk(clk), .rst(rst), .init_done(init_done), .step_req(step_req), .nwords(nwords),
        .bus_last(bus_last), .comp_done(comp_done), .ready(ready), .busy(busy),
        .enter_host(enter_host), .in_host(in_host), .in_halo(in_halo), .halo_base(halo_base),
        .enter_comp(enter_comp), .in_comp(in_comp), .bank(bank), .cycles(step_cycles), .step_no(step_no));

    wire [LANES-1:0] bus_wr;
    wire [LANES*HWW-1:0] bus_words;
    cnn_bus #(.LAT(BUS_LAT), .NUM(BUS_NUM), .DEN(BUS_DEN), .FAW(FAW), .SB(SB)) u_bus (
        .clk(clk), .rst(rst), .enter(enter_host), .active(in_host), .nwords(nwords),
        .host_words(host_words), .take(host_take), .wr_en(bus_wr), .wr_words(bus_words),
        .last(bus_last));

    // ------------------------------------------------------------------ template memories
    wire [P*TAW-1:0] ln_addr;
    wire [P*G*CB-1:0] ln_data;
    wire [P*CWB-1:0] b_cell;
    wire [P*LWB-1:0] b_p;
    wire [P*AB-1:0] b_data;
    wire [P*CWB-1:0] f_cell;
    wire [P-1:0] f_data;
    wire [P*G*CWB-1:0] nb_cell;
    wire [P*G*4-1:0] nb_slot;
    wire [P*G-1:0] nb_present;

    cnn_tmem #(.ROWS(ROWS), .COLS(COLS), .L(L), .P(P), .G(G), .TMAX(TMAX), .TAW(TAW), .TCL(TCL), .CB(CB),
               .AB(AB), .BIAS_LS(BIAS_LS), .NBW(NBW), .HAS_LANE(HAS_COEF | HAS_SELF | HAS_INPUT),
               .HAS_BIAS(HAS_BIAS), .HAS_FIXED(HAS_FIXED), .HAS_NBR(HAS_NBR),
               .BIAS_FILE(BIAS_FILE), .FIXED_FILE(FIXED_FILE), .NBR_FILE(NBR_FILE)) u_tmem (
        .clk(clk), .ln_addr(ln_addr), .ln_data(ln_data),
        .b_cell(b_cell), .b_p(b_p), .b_data(b_data), .f_cell(f_cell), .f_data(f_data),
        .nb_cell(nb_cell), .nb_slot(nb_slot), .nb_present(nb_present));

    // ------------------------------------------------------------------ force memory (host writes)
    // one copy per PE (each has one synchronous read port); the bus writes every copy
    wire [P*CWB-1:0] frc_cell;
    wire [P*LWB-1:0] frc_p;
    wire [P*SB-1:0] frc_data;
    genvar k;
    generate
        for (k = 0; k < P; k = k + 1) begin : g_force
            if (HAS_INPUT != 0) begin : g_mem
                reg [SB-1:0] fmem [0:N*L-1];
                reg [SB-1:0] rd;
                integer i, j;
                initial
                    for (i = 0; i < N * L; i = i + 1)
                        fmem[i] = {SB{1'b0}};
                always @(posedge clk) begin
                    for (j = 0; j < LANES; j = j + 1)
                        if (bus_wr[j])
                            fmem[bus_words[j*HWW+SB +: FAW]] <= bus_words[j*HWW +: SB];
                    rd <= fmem[cnn_cmul({{(32-CWB){1'b0}}, frc_cell[k*CWB +: CWB]}, L)
                               + {{(32-LWB){1'b0}}, frc_p[k*LWB +: LWB]}];
                end
                assign frc_data[k*SB +: SB] = rd;
            end else begin : g_nomem
                wire unused = &{1'b0, frc_cell[k*CWB +: CWB], frc_p[k*LWB +: LWB], 1'b0};
                assign frc_data[k*SB +: SB] = {SB{1'b0}};
            end
        end
        if (HAS_INPUT == 0) begin : g_noforce
            wire unused = &{1'b0, bus_wr, bus_words, 1'b0};
        end
    endgenerate

    // ------------------------------------------------------------------ processing elements
    wire [P*HW*SB-1:0] tx;
    wire [P*32-1:0] ev;
    wire [P*SB-1:0] pe_dbg_u;
    wire [P*VB-1:0] pe_dbg_w;
    wire [P-1:0] pe_sel;
    generate
        for (k = 0; k < P; k = k + 1) begin : g_pe
            localparam integer C0 = (k * COLS) / P;
            localparam integer C1 = ((k + 1) * COLS) / P;
            localparam integer CLWB = cnn_abits(C1 - C0);
            localparam integer KL = (k + P - 1) % P;
            localparam integer KR = (k + 1) % P;
            wire [31:0] ldc = {{(32-CCW){1'b0}}, ld_c} - C0;
            wire [31:0] dbc = {{(32-CCW){1'b0}}, dbg_c} - C0;
            wire ld_in = (ldc < C1 - C0);        // unsigned: also false left of the stripe
            assign pe_sel[k] = (dbc < C1 - C0);
            wire [31:0] c0f = C0;
            wire [CCW-1:0] c0w = c0f[CCW-1:0];  // the PE's stripe (a strap: equal stripes share a module)
            wire unused = &{1'b0, ldc, dbc, c0f, 1'b0};
            cnn_pe #(.ROWS(ROWS), .COLS(COLS), .L(L), .K(K), .G(G), .D(D), .SW(C1 - C0), .PES(P),
                     .SB(SB), .SF(SF), .VB(VB), .VF(VF), .CB(CB), .CF(CF), .TK(TK), .EF(EF), .DITHER(DITHER), .SEED(SEED), .AB(AB),
                     .KIND(KIND),
                     .RMODE(RMODE), .OMODE(OMODE), .AMODE(AMODE), .BND_R(BND_R), .BND_C(BND_C),
                     .SV(SV), .HAS_FIXED(HAS_FIXED), .HAS_NBR(HAS_NBR), .HAS_BIAS(HAS_BIAS),
                     .HAS_INPUT(HAS_INPUT), .TMAX(TMAX), .HW(HW), .TAW(TAW),
                     .NTAPS_FILE(NTAPS_FILE)) u_pe (
                .clk(clk), .c0(c0w), .rst(rst), .init_done(pe_init[k]), .bank(bank), .step_no(step_no), .enter_comp(enter_comp),
                .in_comp(in_comp), .comp_done(pe_done[k]), .in_halo(in_halo), .halo_base(halo_base),
                .tx_data(tx[k*HW*SB +: HW*SB]), .rx_left(tx[KL*HW*SB +: HW*SB]),
                .rx_right(tx[KR*HW*SB +: HW*SB]),
                .tm_addr(ln_addr[k*TAW +: TAW]), .tm_data(ln_data[k*G*CB +: G*CB]),
                .bias_cell(b_cell[k*CWB +: CWB]), .bias_p(b_p[k*LWB +: LWB]), .bias_data(b_data[k*AB +: AB]),
                .fix_cell(f_cell[k*CWB +: CWB]), .fix_data(f_data[k]),
                .nb_cell(nb_cell[k*G*CWB +: G*CWB]), .nb_slot(nb_slot[k*G*4 +: G*4]),
                .nb_present(nb_present[k*G +: G]),
                .frc_cell(frc_cell[k*CWB +: CWB]), .frc_p(frc_p[k*LWB +: LWB]), .frc_data(frc_data[k*SB +: SB]),
                .ld_en(ld_en && ld_in), .ld_b(ld_b), .ld_r(ld_r), .ld_cl(ldc[CLWB-1:0]), .ld_p(ld_p), .ld_u(ld_u), .ld_w(ld_w),
                .dbg_r(dbg_r), .dbg_cl(dbc[CLWB-1:0]), .dbg_p(dbg_p),
                .dbg_u(pe_dbg_u[k*SB +: SB]), .dbg_w(pe_dbg_w[k*VB +: VB]), .ev_count(ev[k*32 +: 32]));
        end
    endgenerate

    // ------------------------------------------------------------------ debug read mux, events
    reg [SB-1:0] dbg_u_r;
    reg [VB-1:0] dbg_w_r;
    reg [31:0] ev_sum;
    integer m;
    always @* begin
        dbg_u_r = {SB{1'b0}};
        dbg_w_r = {VB{1'b0}};
        ev_sum = 32'd0;
        for (m = 0; m < P; m = m + 1) begin
            if (pe_sel[m]) begin
                dbg_u_r = pe_dbg_u[m*SB +: SB];
                dbg_w_r = pe_dbg_w[m*VB +: VB];
            end
            ev_sum = ev_sum + ev[m*32 +: 32];
        end
    end
    assign dbg_u = dbg_u_r;
    assign dbg_w = dbg_w_r;
    assign events = ev_sum;
endmodule

`default_nettype wire
